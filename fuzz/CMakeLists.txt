# libFuzzer targets for the decoders (docs/CONTRIBUTING.md, "Errors and untrusted input"). Built by
#   scripts/build --fuzz (or --asan, with the unit tests) into build-asan/
# and run e.g. build-asan/fuzz/fuzz_pcd fuzz/corpus/pcd -max_total_time=60.
telemesh_add_fuzzer(fuzz_ply SOURCES fuzz_ply.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_pcd SOURCES fuzz_pcd.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_png_depth SOURCES fuzz_png_depth.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_depth_zstd SOURCES fuzz_depth_zstd.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_tiff SOURCES fuzz_tiff.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_pgm SOURCES fuzz_pgm.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_rig_json SOURCES fuzz_rig_json.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_opencv_xml SOURCES fuzz_opencv_xml.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_trajectory SOURCES fuzz_trajectory.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_jpeg SOURCES fuzz_jpeg.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_obj SOURCES fuzz_obj.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_glb SOURCES fuzz_glb.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_azure_calibration SOURCES fuzz_azure_calibration.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_wav SOURCES fuzz_wav.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_audio SOURCES fuzz_audio.cpp LIBS telemesh::codec)
telemesh_add_fuzzer(fuzz_wire SOURCES fuzz_wire.cpp LIBS telemesh::codec)
telemesh_add_fuzzer(fuzz_mesh_frame SOURCES fuzz_mesh_frame.cpp LIBS telemesh::codec)
telemesh_add_fuzzer(fuzz_udp_fragments SOURCES fuzz_udp_fragments.cpp LIBS telemesh::codec)
telemesh_add_fuzzer(fuzz_map_file SOURCES fuzz_map_file.cpp LIBS telemesh::fusion)
telemesh_add_fuzzer(fuzz_imu_csv SOURCES fuzz_imu_csv.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_map_update SOURCES fuzz_map_update.cpp LIBS telemesh::codec)
telemesh_add_fuzzer(fuzz_velodyne SOURCES fuzz_velodyne.cpp LIBS telemesh::io)
telemesh_add_fuzzer(fuzz_map_node SOURCES fuzz_map_node.cpp LIBS telemesh::codec)
telemesh_add_fuzzer(fuzz_lidar_codec SOURCES fuzz_lidar_codec.cpp LIBS telemesh::fleet)
telemesh_add_fuzzer(fuzz_uplink SOURCES fuzz_uplink.cpp LIBS telemesh::fleet)

# Seed corpora from telemesh's own writers (an ordinary program, not a fuzzer).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE telemesh::io telemesh::codec)
target_link_libraries(fuzz_make_seeds PRIVATE telemesh::fleet)  # Lidar codec and uplink seeds

# `scripts/build --fuzz` builds this target: every fuzzer and what it needs, nothing else.
get_property(_fuzzers GLOBAL PROPERTY TELEMESH_FUZZERS)
add_custom_target(fuzzers DEPENDS ${_fuzzers})
