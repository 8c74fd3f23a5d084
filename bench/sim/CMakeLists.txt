telemesh_add_bench(bench_sim SOURCES studio_bench.cpp LIBS telemesh::sim)
