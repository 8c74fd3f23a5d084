telemesh_add_stage(preprocess SOURCES depth_filter.cpp segmentation.cpp points.cpp normals.cpp DEPENDS core PRIVATE_LIBS fmt::fmt)
