telemesh_add_stage(preprocess SOURCES depth_filter.cpp DEPENDS core)
