telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_terrain_test SOURCES terrain_test.cpp LIBS telemesh::fleet telemesh::sim)
telemesh_add_test(fleet_sending_policy_test SOURCES sending_policy_test.cpp LIBS telemesh::fleet telemesh::sim)
