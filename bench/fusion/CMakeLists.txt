telemesh_add_bench(bench_fusion SOURCES tsdf_bench.cpp frame_tsdf_bench.cpp occupancy_bench.cpp LIBS telemesh::fusion
                   telemesh::meshing telemesh::preprocess telemesh::sim)
# Shares the synthetic test scenes of tests/support.
target_include_directories(bench_fusion PRIVATE ${PROJECT_SOURCE_DIR}/tests)
