telemesh_add_test(harness_test
  SOURCES fusion_test.cpp peers_test.cpp report_test.cpp scoring_test.cpp
          weld_test.cpp
  LIBS telemesh::harness nlohmann_json::nlohmann_json)
