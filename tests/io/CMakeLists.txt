telemesh_add_test(io_test
  SOURCES image_codec_test.cpp rig_folder_test.cpp rig_json_test.cpp
  LIBS telemesh::io)
