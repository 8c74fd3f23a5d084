find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)  # bench fleet: the float-xyz+zstd baseline
telemesh_add_stage(harness
  SOURCES codec_suite.cpp fusion_room.cpp fusion_suite.cpp peers.cpp report.cpp scoring.cpp scan_suite.cpp sim_suite.cpp stream_suite.cpp studio_truth.cpp telepresence_calibration.cpp
          telepresence_case.cpp telepresence_suite.cpp telepresence_texture.cpp telepresence_textured.cpp
          weld.cpp
          fleet_suite.cpp
  DEPENDS core io sim eval registration fusion meshing texture codec transport pipeline fleet
  PUBLIC_LIBS nlohmann_json::nlohmann_json
  PRIVATE_LIBS fmt::fmt meshoptimizer::meshoptimizer PkgConfig::ZSTD)
# Most of the harness includes its JSON reports (report.hpp).
telemesh_precompile(telemesh_harness <nlohmann/json.hpp>)
