telemesh_add_stage(preprocess SOURCES depth_filter.cpp points.cpp DEPENDS core)
