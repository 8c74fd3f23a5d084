telemesh_add_bench(bench_io SOURCES io_bench.cpp LIBS telemesh::io)
