# The fleet stage (docs/fleet.md): robot ingest, IMU-GPS to world, ground segmentation, terrain nodes, the sending
# policy, and the workers that share scans through Redis Streams or in-process queues.
telemesh_add_stage(fleet
  SOURCES types.cpp
          robot_source.cpp
  DEPENDS core io sim codec)
