telemesh_add_bench(bench_io SOURCES io_bench.cpp depth_codec_bench.cpp LIBS telemesh::io)
target_compile_definitions(bench_io PRIVATE TELEMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
