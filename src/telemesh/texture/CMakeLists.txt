telemesh_add_stage(texture SOURCES vertex_color.cpp DEPENDS core)
