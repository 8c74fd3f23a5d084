telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_robot_source_test SOURCES robot_source_test.cpp LIBS telemesh::fleet telemesh::sim telemesh::io)
