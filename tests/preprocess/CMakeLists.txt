telemesh_add_test(preprocess_test SOURCES depth_filter_test.cpp filters_test.cpp segmentation_test.cpp normals_test.cpp LIBS telemesh::preprocess telemesh::sim)
telemesh_add_test(preprocess_points_test SOURCES test_points.cpp LIBS telemesh::preprocess telemesh::sim)
# The baseline (SSE2) copies of the loops that also have an AVX2 one (core/cpu_features.hpp; TELEMESH_NO_AVX2 turns them off).
add_test(NAME preprocess_test.baseline_isa COMMAND preprocess_test --gtest_filter=FlyingPixels.*:FusedCleanup.*)
set_tests_properties(preprocess_test.baseline_isa PROPERTIES LABELS unit ENVIRONMENT "TELEMESH_NO_AVX2=1")
