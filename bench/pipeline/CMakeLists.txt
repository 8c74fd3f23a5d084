telemesh_add_bench(bench_pipeline SOURCES capture_bench.cpp LIBS telemesh::pipeline telemesh::sim)
