# Command-line tests: the built program and the scripts, run as a user would.
foreach(t cli_basics check_deps eval bench_fusion bench_scan reconstruct scan fleet calibrate simulate_fleet record_replay bad_input info_datasets surface_options stream stream_udp vectors demo_script)
  add_test(NAME cli.${t} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${t}.sh $<TARGET_FILE:telemesh> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli.${t} PROPERTIES LABELS "integration" TIMEOUT 300)
endforeach()
# The Khronos glTF validator on every GLB variant; exit 77 (skipped) without its npm folder.
add_test(NAME cli.gltf_validator COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/gltf_validator.sh $<TARGET_FILE:telemesh> ${PROJECT_SOURCE_DIR})
set_tests_properties(cli.gltf_validator PROPERTIES LABELS "integration" TIMEOUT 600 SKIP_RETURN_CODE 77)
# The fleet's processes on a real redis-server with faults; exit 77 (skipped) without redis-server.
add_test(NAME cli.fleet_cluster COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fleet_cluster.sh $<TARGET_FILE:telemesh> ${PROJECT_SOURCE_DIR})
set_tests_properties(cli.fleet_cluster PROPERTIES LABELS "integration" TIMEOUT 300 SKIP_RETURN_CODE 77)
