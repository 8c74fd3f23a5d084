telemesh_add_test(codec_wire_test SOURCES wire_test.cpp messages_test.cpp fragments_test.cpp LIBS telemesh::codec)
telemesh_add_test(codec_mesh_test SOURCES mesh_codec_test.cpp frame_test.cpp
                  LIBS telemesh::codec telemesh::texture telemesh::pipeline telemesh::sim telemesh::eval
                  SHARED_FIXTURES StudioFrame)
telemesh_add_test(codec_audio_test SOURCES audio_test.cpp LIBS telemesh::codec)
telemesh_add_test(codec_map_update_test SOURCES map_update_test.cpp LIBS telemesh::codec)
telemesh_add_test(codec_map_node_test SOURCES map_node_test.cpp LIBS telemesh::codec)
