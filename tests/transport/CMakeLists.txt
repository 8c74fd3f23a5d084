telemesh_add_test(transport_test SOURCES relay_test.cpp delivery_test.cpp udp_test.cpp LIBS telemesh::transport telemesh::codec nlohmann_json::nlohmann_json)
