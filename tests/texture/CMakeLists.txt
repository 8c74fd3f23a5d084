telemesh_add_test(texture_test SOURCES vertex_color_test.cpp texture_test.cpp studio_texture_test.cpp
  view_texture_crop_test.cpp downsample_test.cpp
  LIBS telemesh::texture telemesh::pipeline telemesh::sim telemesh::eval telemesh::io
  SHARED_FIXTURES StudioTexture StudioCrop)
