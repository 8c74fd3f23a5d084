telemesh_add_stage(preprocess SOURCES depth_filter.cpp segmentation.cpp DEPENDS core PRIVATE_LIBS fmt::fmt)
