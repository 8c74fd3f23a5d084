// OpenNI2 sources (optional: built when CMake finds libopenni2-dev; `telemesh --version` lists
// "openni2"): `.oni` recordings and live devices (Kinect v1, Xtion, Orbbec) through OpenNI2's C++
// API.
#pragma once

#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/io/source.hpp"

namespace telemesh::io {

// Whether this build reads OpenNI2 devices and .oni files.
bool OpenNi2Supported();

// `uri`: a path to an .oni file, or a device URI (empty: the first device). Depth is 1 mm units
// (100 um streams are converted), colour RGB888 registered to depth when the device supports it;
// intrinsics from the streams' fields of view with the principal point at the centre. Errors name
// "openni2" and the file or URI; kUnsupported when the build lacks OpenNI2, kNotFound when no
// device is connected.
Expected<OpenedSource> OpenOpenNi2(const std::string& uri, bool is_file,
                                   const SourceOptions& options);

}  // namespace telemesh::io
