telemesh_add_stage(texture
  SOURCES vertex_color.cpp view_texture.cpp atlas.cpp texture.cpp render.cpp
  DEPENDS core)
