find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)  # Debian libzstd-dev: swapped-out blocks

telemesh_add_stage(fusion SOURCES tsdf_kernel.cpp tsdf_volume.cpp raycast.cpp block_codec.cpp block_swap.cpp map_file.cpp frame_tsdf.cpp point_volume.cpp
                   DEPENDS core PRIVATE_LIBS PkgConfig::ZSTD nlohmann_json::nlohmann_json fmt::fmt)
