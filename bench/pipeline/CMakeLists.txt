telemesh_add_bench(bench_pipeline SOURCES capture_bench.cpp LIBS telemesh::pipeline telemesh::sim)
# Shares the desk studio of tests/support.
target_include_directories(bench_pipeline PRIVATE ${PROJECT_SOURCE_DIR}/tests)
