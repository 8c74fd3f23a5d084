// telemesh info PATH [--json]: describe a dataset, recording, point cloud, mesh or folder of them.
#include <chrono>
#include <cstdio>
#include <optional>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "telemesh/io/info.hpp"
#include "telemesh/io/replay.hpp"

namespace telemesh::app {
namespace {

nlohmann::json IntrinsicsJson(const PinholeIntrinsics& k) {
  return {{"width", k.width}, {"height", k.height}, {"fx", k.fx},
          {"fy", k.fy},       {"cx", k.cx},         {"cy", k.cy}};
}

nlohmann::json ToJson(const io::PathInfo& info) {
  nlohmann::json j;
  j["path"] = info.path.string();
  j["kind"] = info.kind;
  j["format"] = info.format;
  if (!info.rig.sensors.empty()) {
    nlohmann::json sensors = nlohmann::json::array();
    for (const SensorCalibration& s : info.rig.sensors) {
      const Distortion& d = s.depth_camera.distortion;
      sensors.push_back({{"name", s.name},
                         {"depth", IntrinsicsJson(s.depth_camera.intrinsics)},
                         {"color", IntrinsicsJson(s.color_camera.intrinsics)},
                         {"distortion", {d.k1, d.k2, d.p1, d.p2, d.k3, d.k4, d.k5, d.k6}},
                         {"depth_units_per_m", s.depth_units_per_m}});
    }
    j["sensors"] = sensors;
    const SensorCalibration& s0 = info.rig.sensors[0];
    const PinholeIntrinsics& k = s0.depth_camera.intrinsics;
    j["resolution"] = {{"width", k.width}, {"height", k.height}};
    j["intrinsics"] = IntrinsicsJson(k);
    j["depth_scale"] = s0.depth_units_per_m;
  }
  if (info.meta) {
    const io::SourceMeta& m = *info.meta;
    j["frames"] = m.frames;
    j["has_ground_truth"] = m.has_ground_truth;
    j["frames_with_ground_truth"] = m.frames_with_ground_truth;
    j["has_color"] = m.has_color;
    j["has_masks"] = m.has_masks;
    j["time_span"] = {{"first_ns", m.t_first_ns},
                      {"last_ns", m.t_last_ns},
                      {"duration_s", static_cast<double>(m.t_last_ns - m.t_first_ns) * 1e-9},
                      {"synthesized", m.timestamps_synthesized}};
    if (m.timestamps_synthesized) j["time_span"]["nominal_rate_hz"] = m.nominal_rate_hz;
    if (m.stated_intrinsics) j["stated_intrinsics"] = IntrinsicsJson(*m.stated_intrinsics);
  } else if (info.kind != "collection") {
    j["frames"] = 0;
    j["has_ground_truth"] = false;
  }
  if (info.depth) {
    const io::DepthStats& d = *info.depth;
    j["depth_range"] = {{"min_m", d.min_m},
                        {"max_m", d.max_m},
                        {"median_m", d.median_m},
                        {"p01_m", d.p01_m},
                        {"p99_m", d.p99_m},
                        {"valid_fraction", d.valid_fraction},
                        {"frames_sampled", d.frames_sampled}};
  }
  if (info.kind != "rgbd" && info.kind != "collection") {
    j["points"] = info.points;
    j["finite_points"] = info.finite_points;
    if (info.triangles) j["triangles"] = info.triangles;
    if (info.width) j["width"] = info.width;
    if (info.height) j["height"] = info.height;
    if (!info.fields.empty()) j["fields"] = info.fields;
    if (!info.encoding.empty()) j["encoding"] = info.encoding;
    if (info.bit_depth) j["bit_depth"] = info.bit_depth;
    if (info.bounds) {
      const Aabb& b = *info.bounds;
      j["bounds"] = {{"min", {b.min.x(), b.min.y(), b.min.z()}},
                     {"max", {b.max.x(), b.max.y(), b.max.z()}}};
    }
  }
  if (!info.notes.empty()) j["notes"] = info.notes;
  if (info.kind == "collection") {
    j["sensors"] = nlohmann::json::array();
    j["frames"] = 0;
    j["has_ground_truth"] = false;
    nlohmann::json items = nlohmann::json::array();
    for (const io::PathInfo& i : info.items) items.push_back(ToJson(i));
    j["items"] = items;
  }
  return j;
}

void PrintText(const io::PathInfo& info, int indent) {
  const std::string pad(static_cast<std::size_t>(indent), ' ');
  std::string line = fmt::format("{}{}: {} ({})", pad, info.path.string(), info.format, info.kind);
  std::fputs((line + "\n").c_str(), stdout);
  auto out = [&](const std::string& s) { std::fputs((pad + "  " + s + "\n").c_str(), stdout); };
  for (const SensorCalibration& s : info.rig.sensors) {
    const PinholeIntrinsics& k = s.depth_camera.intrinsics;
    const PinholeIntrinsics& c = s.color_camera.intrinsics;
    out(fmt::format(
        "sensor {}: depth {} x {}, fx {} fy {} cx {} cy {}, depth scale {} units/m; colour {} x {}",
        s.name, k.width, k.height, k.fx, k.fy, k.cx, k.cy, s.depth_units_per_m, c.width, c.height));
  }
  if (info.meta) {
    const io::SourceMeta& m = *info.meta;
    out(fmt::format("frames: {}; ground truth: {} ({} frames); colour: {}; masks: {}", m.frames,
                    m.has_ground_truth ? "yes" : "no", m.frames_with_ground_truth,
                    m.has_color ? "yes" : "no", m.has_masks ? "yes" : "no"));
    out(fmt::format(
        "time span: {:.3f} s{}", static_cast<double>(m.t_last_ns - m.t_first_ns) * 1e-9,
        m.timestamps_synthesized
            ? fmt::format(" (no timestamps in the data: {} Hz assumed)", m.nominal_rate_hz)
            : ""));
    if (m.stated_intrinsics) {
      const PinholeIntrinsics& k = *m.stated_intrinsics;
      out(fmt::format("stated intrinsics: fx {} fy {} cx {} cy {}", k.fx, k.fy, k.cx, k.cy));
    }
  }
  if (info.depth) {
    const io::DepthStats& d = *info.depth;
    out(
        fmt::format("depth: {:.3f} - {:.3f} m (1-99%: {:.3f} - {:.3f}, median {:.3f}), {:.0f}% "
                    "valid, {} frame(s) sampled",
                    d.min_m, d.max_m, d.p01_m, d.p99_m, d.median_m, d.valid_fraction * 100.0,
                    d.frames_sampled));
  }
  if (info.kind == "point_cloud" || info.kind == "mesh" || info.kind == "lidar_scan") {
    std::string s = fmt::format("points: {} ({} finite)", info.points, info.finite_points);
    if (info.triangles) s += fmt::format(", triangles: {}", info.triangles);
    if (info.width) s += fmt::format(", {} x {}", info.width, info.height);
    if (!info.encoding.empty()) s += ", " + info.encoding;
    if (!info.fields.empty()) s += fmt::format(", fields: {}", fmt::join(info.fields, " "));
    out(s);
  } else if (info.width) {
    out(fmt::format("{} x {}{}", info.width, info.height,
                    info.bit_depth ? fmt::format(", {}-bit", info.bit_depth) : ""));
  }
  {
    if (info.bounds) {
      const Aabb& b = *info.bounds;
      out(fmt::format("bounds: [{:.3f} {:.3f} {:.3f}] - [{:.3f} {:.3f} {:.3f}]", b.min.x(),
                      b.min.y(), b.min.z(), b.max.x(), b.max.y(), b.max.z()));
    }
  }
  for (const std::string& n : info.notes) out("note: " + n);
  for (const io::PathInfo& i : info.items) PrintText(i, indent + 2);
}

struct VerifyResult {
  std::int64_t frame_sets = 0;
  std::int64_t frames = 0;
  std::vector<io::BadFrame> bad;
  double seconds = 0;
};

// Reads every frame of an RGB-D source (paced with --realtime); a bad frame fails unless skip_bad
// is set.
Expected<VerifyResult> Verify(const std::filesystem::path& path, const io::SourceOptions& so,
                              const io::ReplayOptions& ro) {
  TELEMESH_ASSIGN_OR_RETURN(auto src, io::OpenSource(path, so));
  io::ReplaySource replay(std::move(src), ro);
  VerifyResult v;
  const auto t0 = std::chrono::steady_clock::now();
  FrameSet set;
  while (true) {
    TELEMESH_ASSIGN_OR_RETURN(bool more, replay.Next(set));
    if (!more) break;
    ++v.frame_sets;
    v.frames += static_cast<std::int64_t>(set.frames.size());
  }
  v.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  v.bad = replay.bad_frames();
  return v;
}

}  // namespace

void RegisterInfo(CLI::App& app) {
  CLI::App* sub = app.add_subcommand(
      "info", "describe a dataset, recording, point cloud, mesh or folder of them");
  struct Args {
    std::string path;
    bool json = false;
    std::string format;
    int depth_frames = 10;
    bool verify = false;
    bool skip_bad = false;
    bool realtime = false;
  };
  auto args = std::make_shared<Args>();
  sub->add_option("path", args->path,
                  "dataset folder, rig folder, or file (.pcd .ply .obj .glb .bin .png ...)")
      ->required();
  sub->add_flag("--json", args->json, "print JSON instead of text");
  sub->add_option("--format", args->format,
                  "force the RGB-D source format (tum, 7scenes, redwood, ...; default: detected)");
  sub->add_option("--depth-frames", args->depth_frames,
                  "frames sampled for the depth range (0: none)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  sub->add_flag("--verify", args->verify, "read and decode every frame of an RGB-D source");
  sub->add_flag("--skip-bad", args->skip_bad,
                "with --verify: report frames that fail to read and carry on");
  sub->add_flag("--realtime", args->realtime, "with --verify: read at the recorded frame rate");
  OnRun(sub, [args] {
    io::DescribeOptions opt;
    opt.source.format = args->format;
    opt.depth_sample_frames = args->depth_frames;
    opt.skip_bad = args->skip_bad;
    auto info = io::DescribePath(args->path, opt);
    if (!info) return Fail(info.error());
    std::optional<VerifyResult> verified;
    if (args->verify) {
      if (!info->meta) {
        return Fail(Error{ErrorCode::kInvalidArgument,
                          fmt::format("{}: --verify needs an RGB-D source", args->path)});
      }
      io::ReplayOptions ro;
      ro.skip_bad = args->skip_bad;
      ro.realtime = args->realtime;
      auto v = Verify(args->path, opt.source, ro);
      if (!v) return Fail(v.error());
      for (const io::BadFrame& b : v->bad)
        spdlog::warn("bad frame at position {}: {}", b.position, b.error.message);
      verified = std::move(*v);
    }
    if (args->json) {
      nlohmann::json j = ToJson(*info);
      if (verified) {
        nlohmann::json bad = nlohmann::json::array();
        for (const io::BadFrame& b : verified->bad)
          bad.push_back({{"position", b.position}, {"error", b.error.message}});
        j["verify"] = {{"frame_sets_read", verified->frame_sets},
                       {"frames_read", verified->frames},
                       {"bad_frames", bad},
                       {"seconds", verified->seconds}};
      }
      return WriteJson(j, "-");
    }
    PrintText(*info, 0);
    if (verified) {
      std::fputs(fmt::format("verified: {} frame set(s) read in {:.2f} s, {} bad\n",
                             verified->frame_sets, verified->seconds, verified->bad.size())
                     .c_str(),
                 stdout);
    }
    return kExitOk;
  });
}

}  // namespace telemesh::app
