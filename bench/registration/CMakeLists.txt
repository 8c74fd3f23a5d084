telemesh_add_bench(bench_registration SOURCES icp_bench.cpp LIBS telemesh::registration)
