telemesh_add_stage(eval
  SOURCES image_metrics.cpp surface_metrics.cpp trajectory_metrics.cpp triangle_bvh.cpp visibility.cpp
  DEPENDS core)
