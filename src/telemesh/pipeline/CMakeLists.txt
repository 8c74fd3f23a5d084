telemesh_add_stage(pipeline SOURCES capture.cpp live.cpp stream.cpp stream_tiers.cpp DEPENDS core preprocess fusion meshing texture codec transport PRIVATE_LIBS fmt::fmt)
