telemesh_add_test(preprocess_test SOURCES depth_filter_test.cpp filters_test.cpp segmentation_test.cpp normals_test.cpp LIBS telemesh::preprocess telemesh::sim)
telemesh_add_test(preprocess_points_test SOURCES test_points.cpp LIBS telemesh::preprocess telemesh::sim telemesh::eval)
