telemesh_add_bench(bench_preprocess SOURCES points_bench.cpp filters_bench.cpp LIBS telemesh::preprocess)
