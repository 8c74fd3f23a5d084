# cmake -DSRC=... -DOUT=... -DVERSION=... -DBUILD_TYPE=... -DFEATURES=... -DGIT=... -P WriteBuildInfo.cmake
set(hash "unknown")
if(GIT)
  execute_process(COMMAND ${GIT} rev-parse --short=12 HEAD WORKING_DIRECTORY ${SRC}
                  OUTPUT_VARIABLE out OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE rc)
  if(rc EQUAL 0 AND out)
    set(hash ${out})
    execute_process(COMMAND ${GIT} status --porcelain --untracked-files=no WORKING_DIRECTORY ${SRC}
                    OUTPUT_VARIABLE dirty OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    if(dirty)
      set(hash "${hash}-dirty")
    endif()
  endif()
endif()
set(text "// Generated at build time by cmake/WriteBuildInfo.cmake: do not edit.
#pragma once

namespace telemesh::app {
inline constexpr const char* kVersion = \"${VERSION}\";
inline constexpr const char* kGitHash = \"${hash}\";
inline constexpr const char* kBuildType = \"${BUILD_TYPE}\";
inline constexpr const char* kFeatures = \"${FEATURES}\";
}  // namespace telemesh::app
")
set(old "")
if(EXISTS ${OUT})
  file(READ ${OUT} old)
endif()
if(NOT old STREQUAL text)
  file(WRITE ${OUT} "${text}")
endif()
