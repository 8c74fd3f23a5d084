telemesh_add_test(fusion_test SOURCES tsdf_volume_test.cpp tsdf_map_test.cpp map_file_test.cpp frame_tsdf_test.cpp point_volume_test.cpp LIBS telemesh::fusion telemesh::meshing)
# The baseline (SSE2) copies of the loops that also have an AVX2 one (core/cpu_features.hpp; TELEMESH_NO_AVX2 turns them off).
add_test(NAME fusion_test.baseline_isa COMMAND fusion_test --gtest_filter=OccupancyVolume.*:FrameTsdf.*:TsdfMap.*)
set_tests_properties(fusion_test.baseline_isa PROPERTIES LABELS unit ENVIRONMENT "TELEMESH_NO_AVX2=1")
