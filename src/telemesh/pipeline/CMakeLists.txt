telemesh_add_stage(pipeline SOURCES capture.cpp live.cpp scan.cpp stream.cpp stream_tiers.cpp DEPENDS core preprocess tracking fusion meshing texture codec transport PRIVATE_LIBS fmt::fmt)
