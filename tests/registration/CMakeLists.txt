telemesh_add_test(registration_test SOURCES icp_test.cpp calibration_test.cpp LIBS telemesh::registration telemesh::sim)
