telemesh_add_test(storage_test SOURCES map_store_test.cpp redis_test.cpp LIBS telemesh::storage)
