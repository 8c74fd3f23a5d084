telemesh_add_test(io_test
  SOURCES depth_zstd_test.cpp openni2_test.cpp image_codec_test.cpp rig_folder_test.cpp rig_json_test.cpp
          azure_kinect_test.cpp bad_input_test.cpp dataset_test.cpp formats_test.cpp replay_test.cpp
          wav_test.cpp depth_formats_test.cpp
  LIBS telemesh::io nlohmann_json::nlohmann_json)
# The bad-input suite also checks `telemesh info`'s exit code on the built program, where this build
# has it (the sanitizer build has no apps).
if(TARGET telemesh)
  add_dependencies(io_test telemesh)
  target_compile_definitions(io_test PRIVATE TELEMESH_CLI="$<TARGET_FILE:telemesh>")
endif()
# Velodyne packets and pcap: round trips a simulated revolution, so it links the simulator.
telemesh_add_test(velodyne_test SOURCES velodyne_test.cpp LIBS telemesh::io telemesh::sim)
target_sources(io_test PRIVATE lidar_pcd_test.cpp)  # organized Lidar PCDs
