telemesh_add_bench(bench_codec SOURCES codec_bench.cpp LIBS telemesh::codec telemesh::texture telemesh::pipeline
                   telemesh::sim)
