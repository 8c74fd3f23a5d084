telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_terrain_test SOURCES terrain_test.cpp LIBS telemesh::fleet telemesh::sim)
