#include "telemesh/io/file.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <system_error>

#include <fmt/format.h>

namespace telemesh::io {
namespace fs = std::filesystem;
namespace {

Error IoError(const fs::path& path, std::string_view what) {
  return Error{ErrorCode::kIo,
               fmt::format("{}: {}: {}", path.string(), what, std::strerror(errno))};
}

template <typename Container>
Expected<Container> ReadWhole(const fs::path& path, std::uint64_t max_bytes) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no such file", path.string()));
  if (fs::is_directory(path, ec)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: is a folder, not a file", path.string()));
  }
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return Unexpected(IoError(path, "cannot open"));
  Container out;
  std::uint8_t buf[1 << 16];
  while (true) {
    const std::size_t n = std::fread(buf, 1, sizeof buf, f);
    if (n == 0) break;
    if (out.size() + n > max_bytes) {
      std::fclose(f);
      return MakeError(ErrorCode::kOutOfRange, fmt::format("{}: larger than the limit of {} bytes",
                                                           path.string(), max_bytes));
    }
    out.insert(out.end(), buf, buf + n);
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return Unexpected(IoError(path, "read failed"));
  return out;
}

}  // namespace

Expected<std::vector<std::uint8_t>> ReadFileBytes(const fs::path& path, std::uint64_t max_bytes) {
  return ReadWhole<std::vector<std::uint8_t>>(path, max_bytes);
}

Expected<std::string> ReadFileText(const fs::path& path, std::uint64_t max_bytes) {
  return ReadWhole<std::string>(path, max_bytes);
}

Status WriteFileAtomic(const fs::path& path, std::span<const std::uint8_t> bytes) {
  std::error_code ec;
  if (path.has_parent_path()) fs::create_directories(path.parent_path(), ec);
  if (ec) {
    return MakeError(ErrorCode::kIo, fmt::format("{}: cannot create folder: {}",
                                                 path.parent_path().string(), ec.message()));
  }
  const fs::path tmp = path.string() + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return Unexpected(IoError(tmp, "cannot create"));
  const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const bool closed = std::fclose(f) == 0;
  if (!ok || !closed) {
    fs::remove(tmp, ec);
    return Unexpected(IoError(tmp, "write failed"));
  }
  fs::rename(tmp, path, ec);
  if (ec)
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot rename into place: {}", path.string(), ec.message()));
  return {};
}

Status WriteFileAtomic(const fs::path& path, std::string_view text) {
  return WriteFileAtomic(
      path, std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
}

bool IsFile(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

bool IsDir(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

}  // namespace telemesh::io
