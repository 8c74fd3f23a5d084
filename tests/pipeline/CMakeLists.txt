telemesh_add_test(pipeline_test SOURCES capture_test.cpp methods_test.cpp scan_test.cpp scan_map_test.cpp source_reader_test.cpp stream_tiers_test.cpp stream_test.cpp LIBS telemesh::pipeline telemesh::sim telemesh::eval
  SHARED_FIXTURES StreamEnds
  INTEGRATION_TESTS ScanPipeline.FrameToModelTrackingFollowsTheReferencePath)
telemesh_add_test(pipeline_scan_publisher_test SOURCES scan_publisher_test.cpp LIBS telemesh::pipeline telemesh::sim)
# The long scans run optimized only (integration); the sanitizer build keeps the de-integration check.
telemesh_add_test(scan_long_test SOURCES scan_long_test.cpp scan_loop_test.cpp LIBS telemesh::pipeline telemesh::sim telemesh::eval telemesh::io
  INTEGRATION_TESTS ScanLong.* ScanLoop.RoomTrajectoryWithinOneCentimetre ScanLoop.DetectorFindsTheRevisitAndNothingElse)
