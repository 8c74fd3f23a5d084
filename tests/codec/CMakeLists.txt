telemesh_add_test(codec_wire_test SOURCES wire_test.cpp messages_test.cpp LIBS telemesh::codec)
telemesh_add_test(codec_audio_test SOURCES audio_test.cpp LIBS telemesh::codec)
