// Whole-file reads and atomic writes with errors that name the path.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "telemesh/core/expected.hpp"

namespace telemesh::io {

// Reads the whole file. kNotFound if it does not exist; kOutOfRange beyond `max_bytes` (default 4
// GiB).
Expected<std::vector<std::uint8_t>> ReadFileBytes(const std::filesystem::path& path,
                                                  std::uint64_t max_bytes = std::uint64_t{4} << 30);
Expected<std::string> ReadFileText(const std::filesystem::path& path,
                                   std::uint64_t max_bytes = std::uint64_t{1} << 30);

// Writes to "<path>.tmp" and renames it over `path`, so a failed write never leaves a half file
// where a good one was. Creates missing parent folders.
Status WriteFileAtomic(const std::filesystem::path& path, std::span<const std::uint8_t> bytes);
Status WriteFileAtomic(const std::filesystem::path& path, std::string_view text);

// Reads `path` and returns decode(bytes) (an Expected or a Status), with any error prefixed by the
// file's name.
template <typename Decode>
auto DecodeFile(const std::filesystem::path& path, Decode&& decode)
    -> decltype(decode(std::span<const std::uint8_t>())) {
  auto bytes = ReadFileBytes(path);
  if (!bytes) return Unexpected(std::move(bytes).error());
  auto result = decode(std::span<const std::uint8_t>(*bytes));
  if (!result) return Unexpected(result.error().WithContext(path.string()));
  return result;
}

// Whether `path` names an existing regular file / folder (false on any error).
bool IsFile(const std::filesystem::path& path);
bool IsDir(const std::filesystem::path& path);

}  // namespace telemesh::io
