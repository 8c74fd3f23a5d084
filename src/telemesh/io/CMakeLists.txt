find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)

telemesh_add_stage(io
  SOURCES file.cpp image_file.cpp jpeg.cpp ply.cpp png.cpp rig_folder.cpp rig_json.cpp
  DEPENDS core
  PRIVATE_LIBS PNG::PNG PkgConfig::TURBOJPEG nlohmann_json::nlohmann_json)
