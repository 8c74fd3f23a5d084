telemesh_add_test(texture_test SOURCES vertex_color_test.cpp LIBS telemesh::texture)
