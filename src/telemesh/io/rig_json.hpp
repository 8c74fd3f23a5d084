// rig.json: a rig's sensors, intrinsics and extrinsics (docs/formats.md gives the schema).
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"

namespace telemesh::io {

// Parses rig.json text. Errors name the field and value ("sensors[0].depth_camera.fx: -3 is not a
// positive focal length"); `source_name` (a file name) prefixes them. The result passes
// Rig::Validate().
Expected<Rig> ParseRigJson(std::string_view text, std::string_view source_name = "rig.json");
Expected<Rig> ReadRigJson(const std::filesystem::path& path);

// Serializes a rig; ParseRigJson(RigToJson(r)) reproduces r exactly (doubles are written round-trip
// exact).
std::string RigToJson(const Rig& rig);
Status WriteRigJson(const std::filesystem::path& path, const Rig& rig);

}  // namespace telemesh::io
