# The transport stage (docs/relay.md): the relay server and its client library. Asio and Beast stay in the .cpp
# files and internal/ (public headers are Asio-free); only relay.cpp and client.cpp include Beast.
find_package(Boost 1.74 REQUIRED)          # Debian libboost-dev: Asio, Beast (header-only)
find_package(OpenSSL REQUIRED)             # Debian libssl-dev: TLS, constant-time compare

telemesh_add_stage(transport
  SOURCES relay.cpp client.cpp delivery.cpp recording.cpp udp.cpp
  DEPENDS core codec
  PRIVATE_LIBS Boost::headers OpenSSL::SSL OpenSSL::Crypto Threads::Threads nlohmann_json::nlohmann_json)
# One io_context per relay or client, never the process-wide ones Asio can make.
target_compile_definitions(telemesh_transport PRIVATE BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW)
# Clang 14's -fsanitize=function (part of UBSan) cannot place its prologue data beside the split parts of a
# coroutine ("Cannot represent a difference across sections"); the sanitizer build keeps the rest of UBSan here.
if((TELEMESH_FUZZ OR TELEMESH_SANITIZE) AND CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  target_compile_options(telemesh_transport PRIVATE -fno-sanitize=function)
endif()
