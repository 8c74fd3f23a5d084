telemesh_add_test(eval_test
  SOURCES image_metrics_test.cpp surface_metrics_test.cpp trajectory_metrics_test.cpp triangle_bvh_test.cpp
  LIBS telemesh::eval)
