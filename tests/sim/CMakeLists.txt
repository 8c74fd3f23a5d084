telemesh_add_test(sim_test
  SOURCES body_test.cpp color_scale_test.cpp floor_test.cpp fleet_test.cpp fleet_camera_noise_test.cpp imu_test.cpp lidar_test.cpp navigation_test.cpp noise_test.cpp render_test.cpp
          noise_features_test.cpp rig_test.cpp room_scan_test.cpp studio_test.cpp
  LIBS telemesh::sim telemesh::io)
