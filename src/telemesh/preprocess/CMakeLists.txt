telemesh_add_stage(preprocess SOURCES depth_filter.cpp DEPENDS core PRIVATE_LIBS fmt::fmt)
