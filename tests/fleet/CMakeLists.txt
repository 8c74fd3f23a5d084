telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_broker_test SOURCES broker_test.cpp LIBS telemesh::fleet)
