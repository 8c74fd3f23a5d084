telemesh_add_test(pipeline_test SOURCES capture_test.cpp LIBS telemesh::pipeline)
