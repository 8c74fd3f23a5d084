telemesh_add_test(registration_test SOURCES ball_target_test.cpp icp_test.cpp calibration_test.cpp LIBS telemesh::registration telemesh::sim)
