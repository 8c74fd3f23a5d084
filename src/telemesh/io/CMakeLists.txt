find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
find_package(liblzf REQUIRED)       # Debian liblzf-dev: PCD binary_compressed
find_package(TinyGLTF REQUIRED)     # Debian libtinygltf-dev: GLB writer and reader
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)  # Debian libzstd-dev: .depth.zst
find_package(TIFF REQUIRED)         # Debian libtiff-dev: 16-bit TIFF depth, TIFF colour
pkg_check_modules(PCAP REQUIRED IMPORTED_TARGET libpcap)  # Debian libpcap-dev: Velodyne pcap captures

# Optional: FFmpeg's demuxer for Azure Kinect .mkv recordings (Debian libavformat-dev, libavcodec-dev).
pkg_check_modules(FFMPEG QUIET IMPORTED_TARGET libavformat libavcodec libavutil)

# Optional: ALSA capture devices for audio sources, "alsa:default" (Debian libasound2-dev).
pkg_check_modules(ALSA QUIET IMPORTED_TARGET alsa)

# Optional: OpenNI2 devices and .oni recordings (Debian libopenni2-dev).
pkg_check_modules(OPENNI2 QUIET IMPORTED_TARGET libopenni2)

telemesh_add_stage(io
  SOURCES depth_zstd.cpp file.cpp image_file.cpp jpeg.cpp ply.cpp png.cpp rig_folder.cpp rig_json.cpp
          azure_kinect.cpp datasets.cpp replay.cpp gltf.cpp info.cpp lidar.cpp obj.cpp openni2.cpp pcd.cpp source.cpp trajectory.cpp
          wav.cpp audio_source.cpp tiff.cpp pnm.cpp
          velodyne.cpp
  DEPENDS core
  PRIVATE_LIBS PNG::PNG PkgConfig::TURBOJPEG nlohmann_json::nlohmann_json liblzf::liblzf TinyGLTF::TinyGLTF PkgConfig::ZSTD
               TIFF::TIFF PkgConfig::PCAP)
if(FFMPEG_FOUND)
  target_compile_definitions(telemesh_io PRIVATE TELEMESH_HAVE_FFMPEG)
  target_link_libraries(telemesh_io PRIVATE PkgConfig::FFMPEG)
  telemesh_add_feature(azure-kinect-mkv)
endif()
if(OPENNI2_FOUND)
  target_compile_definitions(telemesh_io PRIVATE TELEMESH_HAVE_OPENNI2)
  target_link_libraries(telemesh_io PRIVATE PkgConfig::OPENNI2)
  telemesh_add_feature(openni2)
endif()
if(ALSA_FOUND)
  target_compile_definitions(telemesh_io PRIVATE TELEMESH_HAVE_ALSA)
  target_link_libraries(telemesh_io PRIVATE PkgConfig::ALSA)
  telemesh_add_feature(alsa)
endif()
