telemesh_add_stage(pipeline SOURCES capture.cpp stream_tiers.cpp DEPENDS core preprocess fusion meshing texture PRIVATE_LIBS fmt::fmt)
