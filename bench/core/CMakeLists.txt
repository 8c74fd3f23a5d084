telemesh_add_bench(bench_core SOURCES camera_bench.cpp LIBS telemesh::core)
