telemesh_add_test(eval_test
  SOURCES image_metrics_test.cpp open3d_agreement_test.cpp surface_metrics_test.cpp trajectory_metrics_test.cpp
  LIBS telemesh::eval telemesh::io nlohmann_json::nlohmann_json)
