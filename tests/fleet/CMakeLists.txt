telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_georef_test SOURCES georef_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_ground_test SOURCES ground_test.cpp LIBS telemesh::fleet)
