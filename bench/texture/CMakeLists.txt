telemesh_add_bench(bench_texture SOURCES texture_bench.cpp LIBS telemesh::texture telemesh::pipeline
                   telemesh::sim)
