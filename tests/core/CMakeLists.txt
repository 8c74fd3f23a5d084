telemesh_add_test(core_test
  SOURCES alignment_test.cpp bvh_test.cpp camera_test.cpp error_test.cpp geometry_test.cpp image_test.cpp parallel_test.cpp
          raster_test.cpp transform_test.cpp
  LIBS telemesh::core)
