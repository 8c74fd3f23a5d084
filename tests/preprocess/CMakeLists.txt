telemesh_add_test(preprocess_test SOURCES depth_filter_test.cpp filters_test.cpp segmentation_test.cpp LIBS telemesh::preprocess telemesh::sim)
