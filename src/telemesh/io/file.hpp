// Whole-file reads and atomic writes with errors that name the path.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::io {

// Reads the whole file. kNotFound if it does not exist; kOutOfRange beyond `max_bytes` (default 4 GiB).
Expected<std::vector<std::uint8_t>> ReadFileBytes(const std::filesystem::path& path,
                                                  std::uint64_t max_bytes = std::uint64_t{4} << 30);
Expected<std::string> ReadFileText(const std::filesystem::path& path,
                                   std::uint64_t max_bytes = std::uint64_t{1} << 30);

// Writes to "<path>.tmp" and renames it over `path`, so a failed write never leaves a half file where a good one
// was. Creates missing parent folders.
Status WriteFileAtomic(const std::filesystem::path& path, std::span<const std::uint8_t> bytes);
Status WriteFileAtomic(const std::filesystem::path& path, std::string_view text);

}  // namespace telemesh::io
