telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
