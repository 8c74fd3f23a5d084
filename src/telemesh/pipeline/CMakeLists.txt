telemesh_add_stage(pipeline SOURCES capture.cpp DEPENDS core preprocess fusion meshing PRIVATE_LIBS fmt::fmt)
