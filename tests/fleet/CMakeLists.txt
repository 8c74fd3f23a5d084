telemesh_add_test(fleet_test SOURCES types_test.cpp LIBS telemesh::fleet)
find_package(PkgConfig REQUIRED)  # the Lidar codec test measures float xyz + zstd as a baseline
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
telemesh_add_test(fleet_lidar_codec_test SOURCES lidar_codec_test.cpp LIBS telemesh::fleet PkgConfig::ZSTD)
telemesh_add_test(fleet_uplink_test SOURCES uplink_test.cpp LIBS telemesh::fleet)
