# build_info.hpp (version, git hash, build type, optional features) is regenerated on every build by
# cmake/WriteBuildInfo.cmake, so the git hash that `telemesh --version` prints is never stale. The file is only
# rewritten when its text changes, so an unchanged tree does not relink.
find_package(Git QUIET)
