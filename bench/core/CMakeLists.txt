telemesh_add_bench(bench_core SOURCES bvh_bench.cpp camera_bench.cpp LIBS telemesh::core)
