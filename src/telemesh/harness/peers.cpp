#include "telemesh/harness/peers.hpp"

#include <fstream>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"
#include "telemesh/pipeline/internal/capture_access.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;

bool IsNumberArray(const nlohmann::json& j) {
  if (!j.is_array()) return false;
  for (const auto& v : j) {
    if (!v.is_number()) return false;
  }
  return true;
}

Unexpected ParseError(const std::string& what) {
  return MakeError(ErrorCode::kCorrupt, "peer output: " + what);
}

}  // namespace

Expected<PeerRun> ParsePeerOutput(std::string_view text) {
  PeerRun run;
  run.json = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  const nlohmann::json& j = run.json;
  if (j.is_discarded() || !j.is_object()) {
    return ParseError(fmt::format("not a JSON object: '{}'", text.substr(0, 80)));
  }
  for (const char* key : {"sets", "fuse_ms", "mesh_ms"}) {
    if (!j.contains(key) || !IsNumberArray(j[key])) {
      return ParseError(fmt::format("\"{}\" is missing or not an array of numbers", key));
    }
  }
  if (j.contains("triangles") && !IsNumberArray(j["triangles"])) {
    return ParseError("\"triangles\" is not an array of numbers");
  }
  for (const auto& s : j["sets"]) {
    if (!s.is_number_unsigned()) return ParseError("\"sets\" holds a value that is not an index");
    run.sets.push_back(s.get<std::size_t>());
  }
  run.fuse_ms = j["fuse_ms"].get<std::vector<double>>();
  run.mesh_ms = j["mesh_ms"].get<std::vector<double>>();
  if (j.contains("triangles")) run.triangles = j["triangles"].get<std::vector<double>>();
  if (run.sets.empty()) return ParseError("\"sets\" is empty");
  if (run.fuse_ms.size() != run.sets.size() || run.mesh_ms.size() != run.sets.size()) {
    return ParseError(fmt::format("{} sets but {} fuse_ms and {} mesh_ms", run.sets.size(),
                                  run.fuse_ms.size(), run.mesh_ms.size()));
  }
  if (j.contains("meshes")) {
    if (!j["meshes"].is_object()) return ParseError("\"meshes\" is not an object");
    for (const auto& [k, v] : j["meshes"].items()) {
      std::size_t used = 0;
      unsigned long index = 0;
      try {
        index = std::stoul(k, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != k.size() || !v.is_string()) {
        return ParseError(fmt::format("\"meshes\" entry '{}' is not set index -> path", k));
      }
      run.meshes[static_cast<std::size_t>(index)] = v.get<std::string>();
    }
  }
  return run;
}

std::string LastLogLine(const fs::path& log) {
  std::string last;
  if (std::ifstream in(log); in) {
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty() && line != "Aborted" && line.find("core dumped") == std::string::npos) {
        last = line.substr(0, 300);
      }
    }
  }
  return last;
}

Expected<PeerRun> RunPeer(const std::string& command, bool tuned_malloc, const fs::path& log) {
  const std::string cmd = fmt::format(
      "{}{} 2>{}", tuned_malloc ? std::string(kMallocTuned) + " " : "", command, log.string());
  const std::optional<std::string> out = RunCapture(cmd);
  if (!out) {
    const std::string last = LastLogLine(log);
    return MakeError(ErrorCode::kIo, fmt::format("did not start or exited with an error: {}",
                                                 last.empty() ? "no message" : last));
  }
  return ParsePeerOutput(*out);
}

void WarnPeerFailed(const SuiteContext& context, const std::string& what, const Error& error) {
  context.Warn(
      fmt::format("bench telepresence: {} did not run or failed: {} (scripts/setup "
                  "--peers installs it)",
                  what, error.message));
}

std::string JoinSets(const std::vector<std::size_t>& sets) {
  std::string s;
  for (std::size_t i : sets) s.append(s.empty() ? "" : ",").append(std::to_string(i));
  return s;
}

Status ExportSet(pipeline::CapturePipeline& pipe, const Rig& rig, const FrameSet& set,
                 std::size_t index, const Parallel& pool, const fs::path& dir, std::ostream& list) {
  (void)pipe.Process(set, pool);
  Image<std::uint16_t> masked;
  for (const RGBDFrame& f : set.frames) {
    if (f.sensor_id >= rig.size()) continue;
    const auto in = pipeline::internal::LastInput(pipe, f.sensor_id);
    masked = in.depth.raw;
    if (in.mask.size() == masked.size()) {
      for (std::size_t i = 0; i < masked.size(); ++i) {
        if (in.mask.data()[i] == 0) masked.data()[i] = 0;
      }
    }
    const fs::path png = dir / fmt::format("set{:04d}_cam{}.png", index, f.sensor_id);
    TELEMESH_RETURN_IF_ERROR(io::WriteDepthPng(png, masked.view(), 1));
    const PinholeIntrinsics& k = in.intrinsics;
    std::string line =
        fmt::format("{} {} {} {:.9g} {:.9g} {:.9g} {:.9g} {} {} {:.9g}", index, f.sensor_id,
                    png.string(), k.fx, k.fy, k.cx, k.cy, k.width, k.height, in.depth.units_per_m);
    const Eigen::Matrix4d T = rig.sensors[f.sensor_id].T_rig_depth.ToMatrix();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) line.append(fmt::format(" {:.17g}", T(r, c)));
    }
    list << line << '\n';
  }
  if (!list) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot write", dir.string()));
  return {};
}

std::string Open3dCommand(const std::string& source_dir, const fs::path& list, float voxel_m,
                          const pipeline::CaptureConfig& c, int threads, const std::string& save,
                          const fs::path& mesh_dir, const char* volume) {
  return fmt::format(
      "OMP_NUM_THREADS={} /usr/bin/python3 {}/bench/peers/open3d_capture.py --list {} --voxel {} "
      "--trunc {} --depth-max {} --volume {} --warmup 3{}",
      threads, source_dir, list.string(), voxel_m, c.truncation_voxels * voxel_m,
      c.depth.max_depth_m, volume,
      save.empty() ? std::string()
                   : fmt::format(" --save-sets {} --mesh-dir {}", save, mesh_dir.string()));
}

}  // namespace telemesh::harness
