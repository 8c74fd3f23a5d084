telemesh_add_stage(eval
  SOURCES image_metrics.cpp surface_metrics.cpp trajectory_metrics.cpp visibility.cpp
  DEPENDS core)
