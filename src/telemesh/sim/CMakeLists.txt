telemesh_add_stage(sim
  SOURCES body.cpp floor.cpp fleet.cpp lidar.cpp navigation.cpp preview.cpp render.cpp rig_preset.cpp room_scan.cpp
          scene.cpp sensor.cpp sim_source.cpp studio.cpp studio_writer.cpp terrain.cpp
  DEPENDS core io
  PRIVATE_LIBS nlohmann_json::nlohmann_json)
