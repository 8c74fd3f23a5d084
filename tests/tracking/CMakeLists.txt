telemesh_add_test(tracking_test SOURCES allocation_test.cpp rgbd_tracker_test.cpp seven_scenes_test.cpp pose_graph_test.cpp LIBS telemesh::tracking telemesh::io telemesh::eval
  INTEGRATION_TESTS SevenScenesTracking.*)
