find_package(PkgConfig REQUIRED)  # the Lidar codec test measures float xyz + zstd as a baseline
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_broker_test SOURCES broker_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_georef_test SOURCES georef_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_ground_test SOURCES ground_test.cpp LIBS telemesh::fleet
  INTEGRATION_TESTS GroundSegmenter.PatchPlanesOnSimulatedScans GroundSegmenter.VerticalLineOnSimulatedScans)
telemesh_add_test(fleet_lidar_codec_test SOURCES lidar_codec_test.cpp LIBS telemesh::fleet PkgConfig::ZSTD)
telemesh_add_test(fleet_robot_source_test SOURCES robot_source_test.cpp LIBS telemesh::fleet telemesh::sim telemesh::io
  INTEGRATION_TESTS RobotSource.PacingHoldsTheRateAndPaceZeroRunsFast RobotSource.LiveSimMatchesTheFleet)
# The minute-long and multi-scan simulated runs are accuracy checks of the optimized build (integration); the
# sanitizer build keeps the round trips and the small cases.
telemesh_add_test(fleet_sending_policy_test SOURCES sending_policy_test.cpp LIBS telemesh::fleet telemesh::sim
  INTEGRATION_TESTS SendingPolicy.SavesTrafficOverAMinuteAndTheFinalStatesReachTheMap)
telemesh_add_test(fleet_terrain_test SOURCES terrain_test.cpp LIBS telemesh::fleet telemesh::sim
  INTEGRATION_TESTS TerrainNodes.MeshHeightsFollowTheGround TerrainNodes.TrianglesOnlyOverObservedCells
                    TerrainNodes.TextureMatchesTheSceneSeenFromElsewhere TerrainNodes.NonGroundPointsAreColouredAndBounded
                    TerrainNodes.TimePerScan TerrainNodes.ViewRoundTripsThroughTheCodec)
telemesh_add_test(fleet_uplink_test SOURCES uplink_test.cpp LIBS telemesh::fleet)
telemesh_add_test(fleet_run_test SOURCES run_test.cpp LIBS telemesh::fleet
  INTEGRATION_TESTS FleetRun.TwoSimulatedRobotsInOneProcessFillTheMap FleetRun.OverRedisTheSameRunGivesTheSameMap)
telemesh_add_test(fleet_map_server_test SOURCES map_server_test.cpp LIBS telemesh::fleet telemesh::transport
  INTEGRATION_TESTS MapServer.LateViewerGetsEveryNodeThenDeltasAndRegionQueriesAnswer)
