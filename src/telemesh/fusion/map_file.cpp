#include "telemesh/fusion/map_file.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/fusion/internal/block_codec.hpp"

namespace telemesh::fusion {
namespace {

constexpr char kMagic[4] = {'T', 'M', 'A', 'P'};
constexpr std::uint32_t kVersion = 1;
constexpr std::uint32_t kMaxHeaderBytes = 1u << 16;

struct FileCloser {
  std::FILE* f = nullptr;
  ~FileCloser() {
    if (f != nullptr) std::fclose(f);
  }
};

bool WriteU32(std::FILE* f, std::uint32_t v) { return std::fwrite(&v, 4, 1, f) == 1; }
bool ReadU32(std::FILE* f, std::uint32_t& v) { return std::fread(&v, 4, 1, f) == 1; }

nlohmann::json PoseJson(const Transform3d& T) {
  const Eigen::Quaterniond q(T.R);
  return {{"translation", {T.t.x(), T.t.y(), T.t.z()}},
          {"rotation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

}  // namespace

Status SaveMap(const std::filesystem::path& path, const TsdfVolume& volume, BlockSwap* swapped,
               const MapInfo& info) {
  std::filesystem::path tmp = path;
  tmp += ".partial";
  FileCloser out{std::fopen(tmp.c_str(), "wb")};
  const auto io_error = [&](const std::string& what) {
    const std::string why = std::strerror(errno);
    if (out.f != nullptr) std::fclose(out.f);
    out.f = nullptr;
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    return MakeError(ErrorCode::kIo, fmt::format("{}: {}: {}", path.string(), what, why));
  };
  if (out.f == nullptr) return io_error("cannot create the map file");
  const std::uint64_t blocks =
      volume.num_blocks() + (swapped != nullptr ? swapped->stored_blocks() : 0);
  nlohmann::json header = {{"voxel_m", volume.config().voxel_m},
                           {"truncation_m", volume.config().truncation_m},
                           {"block_side", kBlockSide},
                           {"color", volume.has_color()},
                           {"blocks", blocks},
                           {"frames", info.frames}};
  if (info.T_world_cam_last) header["T_world_cam_last"] = PoseJson(*info.T_world_cam_last);
  const std::string text = header.dump();
  if (std::fwrite(kMagic, 1, 4, out.f) != 4 || !WriteU32(out.f, kVersion) ||
      !WriteU32(out.f, static_cast<std::uint32_t>(text.size())) ||
      std::fwrite(text.data(), 1, text.size(), out.f) != text.size()) {
    return io_error("cannot write the header");
  }
  internal::BlockCodecScratch scratch;
  const auto write_block = [&](std::span<const std::uint8_t> packed) -> Status {
    if (!WriteU32(out.f, static_cast<std::uint32_t>(packed.size())) ||
        std::fwrite(packed.data(), 1, packed.size(), out.f) != packed.size()) {
      return io_error("cannot write a block");
    }
    return {};
  };
  for (std::size_t i = 0; i < volume.num_blocks(); ++i) {
    auto n = internal::PackBlock(volume, i, 3, scratch);
    if (!n) return Unexpected(n.error().WithContext(path.string()));
    TELEMESH_RETURN_IF_ERROR(write_block({scratch.packed.data(), *n}));
  }
  if (swapped != nullptr) {
    // The swap holds only blocks the volume does not (they move, never copy).
    TELEMESH_RETURN_IF_ERROR(swapped->ForEachStored(write_block));
  }
  if (std::fflush(out.f) != 0) return io_error("cannot write");
  if (std::fclose(out.f) != 0) {
    out.f = nullptr;
    return io_error("cannot write");
  }
  out.f = nullptr;
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    return MakeError(ErrorCode::kIo,
                     fmt::format("{}: cannot rename {} into place: {}", path.string(),
                                 tmp.filename().string(), ec.message()));
  }
  return {};
}

Expected<LoadedMap> ReadMap(std::FILE* f, const std::string& name, const TsdfConfig& config) {
  const auto corrupt = [&](const std::string& what) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", name, what));
  };
  char magic[4] = {};
  std::uint32_t version = 0, header_bytes = 0;
  if (std::fread(magic, 1, 4, f) != 4 || std::memcmp(magic, kMagic, 4) != 0) {
    return corrupt("not a telemesh map file (no TMAP magic)");
  }
  if (!ReadU32(f, version)) return corrupt("truncated header");
  if (version != kVersion) {
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("{}: map file version {} (this version reads {})", name, version, kVersion));
  }
  if (!ReadU32(f, header_bytes)) return corrupt("truncated header");
  if (header_bytes > kMaxHeaderBytes) {
    return corrupt(fmt::format("header length {} exceeds {}", header_bytes, kMaxHeaderBytes));
  }
  std::string text(header_bytes, '\0');
  if (std::fread(text.data(), 1, header_bytes, f) != header_bytes) {
    return corrupt("truncated header");
  }
  const nlohmann::json header = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!header.is_object()) return corrupt("the header is not a JSON object");
  const auto number = [&](const char* key, double lo, double hi) -> Expected<double> {
    const auto it = header.find(key);
    if (it == header.end() || !it->is_number()) {
      return corrupt(fmt::format("header: '{}' is missing or not a number", key));
    }
    const double v = it->get<double>();
    if (!(v >= lo && v <= hi)) {
      return corrupt(fmt::format("header: {}: {} is outside [{}, {}]", key, v, lo, hi));
    }
    return v;
  };
  TELEMESH_ASSIGN_OR_RETURN(const double voxel_m, number("voxel_m", 1e-4, 10.0));
  TELEMESH_ASSIGN_OR_RETURN(const double truncation_m, number("truncation_m", 1e-4, 100.0));
  TELEMESH_ASSIGN_OR_RETURN(const double side, number("block_side", 1, 1024));
  TELEMESH_ASSIGN_OR_RETURN(const double blocks, number("blocks", 0, 1u << 30));
  if (static_cast<int>(side) != kBlockSide) {
    return MakeError(
        ErrorCode::kUnsupported,
        fmt::format("{}: header: block_side {} (this version has {})", name, side, kBlockSide));
  }
  LoadedMap out{TsdfVolume([&] {
                  TsdfConfig c = config;
                  c.voxel_m = static_cast<float>(voxel_m);
                  c.truncation_m = static_cast<float>(truncation_m);
                  return c;
                }()),
                {}};
  out.info.voxel_m = static_cast<float>(voxel_m);
  out.info.truncation_m = static_cast<float>(truncation_m);
  out.info.blocks = static_cast<std::uint64_t>(blocks);
  if (const auto it = header.find("frames"); it != header.end() && it->is_number_unsigned()) {
    out.info.frames = it->get<std::uint64_t>();
  }
  if (const auto it = header.find("T_world_cam_last"); it != header.end()) {
    const auto& p = *it;
    const bool ok = p.is_object() && p.contains("translation") && p.contains("rotation_xyzw") &&
                    p["translation"].is_array() && p["translation"].size() == 3 &&
                    p["rotation_xyzw"].is_array() && p["rotation_xyzw"].size() == 4;
    double v[7] = {};
    bool numbers = ok;
    for (int i = 0; numbers && i < 3; ++i) {
      numbers = p["translation"][i].is_number();
      if (numbers) v[i] = p["translation"][i].get<double>();
    }
    for (int i = 0; numbers && i < 4; ++i) {
      numbers = p["rotation_xyzw"][i].is_number();
      if (numbers) v[3 + i] = p["rotation_xyzw"][i].get<double>();
    }
    Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (!numbers || !std::isfinite(q.norm()) || std::abs(q.norm() - 1.0) > 1e-3 ||
        !std::isfinite(v[0] + v[1] + v[2])) {
      return corrupt(
          "header: T_world_cam_last is not a pose {translation: [x, y, z], "
          "rotation_xyzw: [unit quaternion]}");
    }
    Transform3d T;
    T.R = q.normalized().toRotationMatrix();
    T.t = Eigen::Vector3d(v[0], v[1], v[2]);
    out.info.T_world_cam_last = T;
  }
  internal::BlockCodecScratch scratch;
  std::vector<std::uint8_t> packed;
  const std::size_t max_bytes = internal::MaxPackedBlockBytes();
  for (std::uint64_t i = 0; i < out.info.blocks; ++i) {
    std::uint32_t n = 0;
    if (!ReadU32(f, n)) {
      return corrupt(fmt::format("ends after {} of {} blocks", i, out.info.blocks));
    }
    if (n == 0 || n > max_bytes) {
      return corrupt(fmt::format("block {}: length {} is not in [1, {}]", i, n, max_bytes));
    }
    packed.resize(n);
    if (std::fread(packed.data(), 1, n, f) != n) {
      return corrupt(fmt::format("ends inside block {} of {}", i, out.info.blocks));
    }
    auto got = internal::UnpackBlock(packed, std::nullopt, out.volume, scratch);
    if (!got) return corrupt(fmt::format("block {}: {}", i, got.error().message));
  }
  out.info.color = out.volume.has_color();
  return out;
}

Expected<LoadedMap> LoadMap(const std::filesystem::path& path, const TsdfConfig& config) {
  FileCloser in{std::fopen(path.c_str(), "rb")};
  if (in.f == nullptr) {
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: cannot open the map file: {}",
                                                       path.string(), std::strerror(errno)));
  }
  return ReadMap(in.f, path.string(), config);
}

}  // namespace telemesh::fusion
