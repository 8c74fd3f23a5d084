# The fleet stage (docs/fleet.md): robot ingest, IMU-GPS to world, ground segmentation, terrain nodes, the sending
# policy, and the workers that share scans through Redis Streams or in-process queues.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)  # the Lidar codec's channels
telemesh_add_stage(fleet
  SOURCES types.cpp
          broker.cpp
          export.cpp
          georef.cpp
          ground.cpp
          lidar_codec.cpp
          robot_source.cpp
          map_server.cpp
          run.cpp
          sending_policy.cpp
          terrain.cpp
          uplink.cpp
          workers.cpp
  DEPENDS core io sim codec storage transport
  PRIVATE_LIBS PkgConfig::ZSTD)
