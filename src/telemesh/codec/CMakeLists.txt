# The codec stage (docs/wire-format.md, docs/codec.md): the wire format and its JSON messages, the mesh frame codec
# (geometry backends, appearance), audio. No Asio here: the clang fuzz build compiles every decoder of this stage.
find_package(PkgConfig REQUIRED)
find_package(liblzf REQUIRED)                                      # Debian liblzf-dev: the raw+lzf baseline
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)            # Debian libzstd-dev
pkg_check_modules(OPUS REQUIRED IMPORTED_TARGET opus)               # Debian libopus-dev: audio
pkg_check_modules(DRACO QUIET IMPORTED_TARGET draco)                # Debian libdraco-dev: the opt-in draco backend

telemesh_add_stage(codec
  SOURCES wire.cpp messages.cpp fragments.cpp mesh_codec.cpp frame.cpp audio.cpp map_update.cpp
          map_node.cpp
  DEPENDS core io
  PRIVATE_LIBS meshoptimizer::meshoptimizer liblzf::liblzf ZLIB::ZLIB PkgConfig::ZSTD PkgConfig::OPUS
               nlohmann_json::nlohmann_json)
if(DRACO_FOUND)
  target_compile_definitions(telemesh_codec PRIVATE TELEMESH_HAVE_DRACO)
  # Debian's libdraco exports its own, older copy of tinygltf (234 tinygltf symbols, for its glTF
  # transcoder). A program that loads libdraco before libtinygltf gets draco's LoadBinaryFromMemory
  # for io's GLB reader, which then fills a tinygltf::Model of another layout (a crash in ~Model).
  # Naming libtinygltf first puts it ahead of libdraco in the dynamic linker's search order.
  find_package(TinyGLTF REQUIRED)
  target_link_libraries(telemesh_codec PRIVATE TinyGLTF::TinyGLTF PkgConfig::DRACO)
  telemesh_add_feature(draco)
endif()
