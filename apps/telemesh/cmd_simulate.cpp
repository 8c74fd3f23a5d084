// telemesh simulate studio|room|floor|fleet|terrain: render the virtual studio (a moving person
// seen by an RGB-D rig) to a rig folder with its ground truth, a hand-held scan (with IMU) of the
// furnished room or of a floor of rooms to a TUM sequence, or robots driving on the terrain
// (HDL-32E Lidar, three cameras, IMU-GPS) to fleet logs (docs/simulator.md, docs/formats.md).
#include <cmath>
#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "progress.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/sim/fleet.hpp"
#include "telemesh/sim/preview.hpp"
#include "telemesh/sim/room_scan.hpp"
#include "telemesh/sim/studio.hpp"
#include "telemesh/sim/studio_writer.hpp"

namespace telemesh::app {
namespace {

struct SimulateArgs {
  std::string scene = "studio";
  std::string rig = "front-back";
  std::string profile = "kinect-v2";
  std::string motion = "wave";
  std::string color = "native";
  std::string color_format = "jpg";
  std::int64_t frames = 300;
  std::uint64_t seed = 1;
  int people = 1;
  double ball_radius_m = 0.0;
  double height_m = 1.75;
  double fps = 30.0;
  double jitter_ms = 0.0;
  double offset_ms = 0.0;
  double perturb_rot_deg = 0.0;
  double perturb_trans_m = 0.0;
  bool no_noise = false;
  bool no_distortion = false;
  bool no_room = false;
  int gt_mesh_every = 1;
  bool no_gt_images = false;
  std::string out;
  std::string preview;
  bool no_progress = false;
  int robots = 3;
  double seconds = 60.0;
  double camera_hz = 10.0;
  double speed_mps = 8.0;
  double area_m2 = 200.0;
  bool no_imu = false;
};

// simulate fleet / terrain: robots driving on the terrain's road, written as fleet logs.
int RunFleet(const SimulateArgs& a, int robots) {
  sim::FleetConfig c;
  c.robots = robots;
  c.seconds = a.seconds;
  c.seed = a.seed;
  c.camera_hz = a.camera_hz;
  c.speed_mps = a.speed_mps;
  if (a.no_noise) {
    c.lidar_noise = {false, false};
    c.nav.imu.accel_noise_density = c.nav.imu.accel_bias_walk = c.nav.imu.accel_bias_initial = 0.0;
    c.nav.imu.gyro_noise_density = c.nav.imu.gyro_bias_walk = c.nav.imu.gyro_bias_initial = 0.0;
    c.nav.gps.horizontal_sigma_m = c.nav.gps.vertical_sigma_m = 0.0;
    c.nav.gps.bias_horizontal_m = c.nav.gps.bias_vertical_m = 0.0;
    c.nav.ins.roll_pitch_sigma_deg = c.nav.ins.yaw_sigma_deg = 0.0;
  }
  auto fleet = sim::Fleet::Create(c, Pool());
  if (!fleet) return Fail(fleet.error());
  sim::Fleet& f = **fleet;
  spdlog::info("simulate: terrain ({} triangles, road {:.0f} m), {} robot(s), {} s, seed {}",
               f.terrain().geometry.triangles.size(), f.terrain().road_length_m, robots, a.seconds,
               a.seed);
  if (!a.preview.empty()) {
    ColorImage sheet;
    sim::FleetPreview(f, Pool(), sheet);
    if (Status st = io::WriteColorImage(a.preview, sheet.view()); !st) return Fail(st.error());
    spdlog::info("simulate: preview written to {}", a.preview);
  }
  if (a.out.empty()) return kExitOk;
  auto writer = sim::FleetWriter::Create(a.out, f);
  if (!writer) return Fail(writer.error());
  // About 1.6 MB per revolution and 70 kB per image (docs/formats.md): say what the run will take
  // on disk.
  const double gb =
      static_cast<double>(writer->steps() * robots) * (1.6e6 + 3 * 7e4 * a.camera_hz / 10.0) * 1e-9;
  spdlog::info("simulate: writing about {:.1f} GB to {}", gb, a.out);
  Progress progress("simulate fleet", writer->steps(), !a.no_progress);
  for (std::int64_t k = 0; k < writer->steps(); ++k) {
    if (Status st = writer->WriteStep(k, Pool()); !st) return Fail(st.error());
    progress.Update(k + 1);
  }
  progress.Finish();
  if (Status st = writer->Close(); !st) return Fail(st.error());
  spdlog::info("simulate: wrote {} Lidar revolutions per robot to {}", writer->steps(), a.out);
  return kExitOk;
}

// simulate room / floor: a hand-held camera scanning the furnished room or the floor of rooms,
// written as a TUM RGB-D sequence with the IMU's samples.
int RunRoom(const SimulateArgs& a, bool floor) {
  sim::RoomScanConfig c;
  c.floor = floor;
  c.floor_config.area_m2 = a.area_m2;
  c.imu = !a.no_imu;
  c.profile = a.profile;
  c.seed = a.seed;
  c.noise = !a.no_noise;
  c.distortion = !a.no_distortion;
  c.fps = a.fps;
  auto scan = sim::RoomScan::Create(c, Pool());
  if (!scan) return Fail(scan.error());
  const sim::RoomScan& sc = **scan;
  if (floor) {
    spdlog::info(
        "simulate: floor of {} rooms and a corridor, {:.1f} m^2, {} triangles; the walk through "
        "every room takes {:.1f} s ({} frames at {} fps)",
        sc.floor().rooms.size(), sc.floor().floor_area_m2, sc.scene().triangles.size(),
        sc.duration_s(), static_cast<std::int64_t>(std::ceil(sc.duration_s() * a.fps)), a.fps);
  }
  spdlog::info("simulate: {}, hand-held {}{}, {} frames, seed {}", floor ? "floor" : "room",
               a.profile, c.imu ? " with IMU" : "", a.frames, a.seed);
  std::optional<sim::TumWriter> writer;
  if (!a.out.empty()) {
    auto w = sim::TumWriter::Create(a.out, **scan);
    if (!w) return Fail(w.error());
    writer.emplace(std::move(*w));
  }
  FrameSet set;
  set.frames.resize(1);
  const std::int64_t frames = a.out.empty() ? 1 : a.frames;
  Progress progress(floor ? "simulate floor" : "simulate room", frames,
                    !a.no_progress && frames > 1);
  for (std::int64_t i = 0; i < frames; ++i) {
    Transform3d T_world_cam;
    if (Status st = (*scan)->Render(i, Pool(), set.frames[0], T_world_cam); !st)
      return Fail(st.error());
    if (Status st = (*scan)->ImuSince(i, set.imu); !st) return Fail(st.error());
    if (i == 0 && !a.preview.empty()) {
      Rig rig;
      SensorCalibration cal;
      cal.depth_camera = (*scan)->profile().depth_camera;
      cal.min_depth_m = (*scan)->profile().min_depth_m;
      cal.max_depth_m = (*scan)->profile().max_depth_m;
      rig.sensors.push_back(cal);
      ColorImage sheet;
      sim::ContactSheet(set, rig, sheet);
      if (Status st = io::WriteColorImage(a.preview, sheet.view()); !st) return Fail(st.error());
    }
    if (writer) {
      if (Status st =
              writer->Write(static_cast<double>(i) / a.fps, set.frames[0], T_world_cam, set.imu);
          !st) {
        return Fail(st.error());
      }
    }
    progress.Update(i + 1);
  }
  progress.Finish();
  if (writer) {
    if (Status st = writer->Close(); !st) return Fail(st.error());
    spdlog::info("simulate: wrote a TUM sequence of {} frames to {}", frames, a.out);
  }
  return kExitOk;
}

int Run(const SimulateArgs& a) {
  if (a.out.empty() && a.preview.empty()) {
    return Fail(
        Error{ErrorCode::kInvalidArgument, "simulate: give --out DIR, --preview FILE, or both"});
  }
  if (a.scene == "room") return RunRoom(a, false);
  if (a.scene == "floor") return RunRoom(a, true);
  if (a.scene == "fleet") return RunFleet(a, a.robots);
  if (a.scene == "terrain") return RunFleet(a, 1);
  if (a.scene != "studio") {
    return Fail(Error{
        ErrorCode::kInvalidArgument,
        fmt::format("simulate: scene '{}' is not studio, room, floor, fleet or terrain", a.scene)});
  }
  sim::StudioConfig c;
  c.rig = a.rig;
  c.profile = a.profile;
  auto motion = sim::ParseMotion(a.motion);
  if (!motion) return Fail(motion.error());
  c.motion = *motion;
  auto color = sim::ParseColorMode(a.color);
  if (!color) return Fail(color.error());
  c.color = *color;
  c.people = a.people;
  c.height_m = a.height_m;
  c.seed = a.seed;
  c.noise = !a.no_noise;
  c.distortion = !a.no_distortion;
  c.fps = a.fps;
  c.jitter_ms = a.jitter_ms;
  c.offset_ms = a.offset_ms;
  c.perturb_rot_deg = a.perturb_rot_deg;
  c.perturb_trans_m = a.perturb_trans_m;
  c.room = !a.no_room;
  c.ball_radius_m = a.ball_radius_m;
  auto studio = sim::Studio::Create(c, Pool());
  if (!studio) return Fail(studio.error());
  sim::Studio& s = **studio;
  spdlog::info("simulate: studio, rig {} ({} cameras), profile {}, motion {}, {} frames, seed {}",
               a.rig, s.rig().size(), a.profile, a.motion, a.frames, a.seed);

  std::optional<sim::StudioWriter> writer;
  if (!a.out.empty()) {
    sim::StudioWriteOptions wo;
    wo.color_extension = "." + a.color_format;
    wo.gt_mesh_every = a.gt_mesh_every;
    wo.gt_images = !a.no_gt_images;
    auto w = sim::StudioWriter::Create(a.out, s, wo);
    if (!w) return Fail(w.error());
    writer.emplace(std::move(*w));
  }
  FrameSet set;
  sim::StudioTruth truth;
  const std::int64_t frames = a.out.empty() ? 1 : a.frames;
  Progress progress("simulate", frames, !a.no_progress && frames > 1);
  for (std::int64_t i = 0; i < frames; ++i) {
    if (Status st = s.Render(i, Pool(), set, &truth); !st) return Fail(st.error());
    if (i == 0 && !a.preview.empty()) {
      ColorImage sheet;
      sim::ContactSheet(set, s.rig(), sheet);
      if (Status st = io::WriteColorImage(a.preview, sheet.view()); !st) return Fail(st.error());
      spdlog::info("simulate: preview of frame 0 written to {}", a.preview);
    }
    if (writer) {
      if (Status st = writer->Write(set, truth, s); !st) return Fail(st.error());
    }
    progress.Update(i + 1);
  }
  progress.Finish();
  if (writer) {
    if (Status st = writer->Close(); !st) return Fail(st.error());
    spdlog::info("simulate: wrote {} frame sets to {}", frames, a.out);
  }
  return kExitOk;
}

}  // namespace

void RegisterSimulate(CLI::App& app) {
  auto a = std::make_shared<SimulateArgs>();
  CLI::App* sub = app.add_subcommand("simulate",
                                     "Render the virtual studio (people seen by an RGB-D rig), a "
                                     "room scan, or Lidar robots on a terrain, with exact "
                                     "ground truth");
  sub->add_option("scene", a->scene,
                  "Scene: studio (people seen by a rig), room (hand-held scan with IMU, TUM "
                  "layout), floor (the same through a floor of furnished rooms), fleet (robots on "
                  "the terrain: Lidar, cameras, IMU-GPS logs), terrain (fleet with one robot)")
      ->default_val("studio");
  sub->add_option("--rig", a->rig, "Rig preset (front-back, ring3, ring4, desk) or a rig.json file")
      ->default_val(a->rig);
  sub->add_option("--profile", a->profile,
                  "Sensor profile: kinect-v2, kinect-v1, realsense-d435, zed-mini")
      ->default_val(a->profile);
  sub->add_option("--motion", a->motion, "Motion: idle, wave, turn, walk, talk")
      ->default_val(a->motion);
  sub->add_option("--frames", a->frames, "Frame sets to render")
      ->default_val(a->frames)
      ->check(CLI::Range(1, 1000000));
  sub->add_option("--seed", a->seed, "Seed of every random draw (same seed: byte-identical output)")
      ->default_val(a->seed);
  sub->add_option("--out", a->out,
                  "Output folder: rig folder (rig.json, frames.csv, images) plus gt/; room: TUM "
                  "sequence; fleet: fleet logs "
                  "(default: none)");
  sub->add_option("--preview", a->preview,
                  "Write a contact sheet of frame 0 (depth and colour per camera; fleet: top view, "
                  "Lidar sweep, robot 0's "
                  "cameras), PNG or JPEG by extension (default: none)");
  sub->add_option("--people", a->people,
                  "People in the studio (0: empty, e.g. a calibration-ball capture; 1 or 2)")
      ->default_val(a->people)
      ->check(CLI::Range(0, 2));
  sub->add_option("--ball-radius", a->ball_radius_m,
                  "Carry a calibration ball of this radius (metres) through the studio, for "
                  "`calibrate --target "
                  "ball` (0: none)")
      ->default_val(a->ball_radius_m)
      ->check(CLI::Range(0.0, 0.5));
  sub->add_option("--height", a->height_m, "Height of the first person in metres")
      ->default_val(a->height_m)
      ->check(CLI::Range(1.6, 1.9));
  sub->add_option("--color", a->color,
                  "Colour: native (own camera), registered (in the depth camera), none")
      ->default_val(a->color);
  sub->add_option("--color-format", a->color_format, "Colour image format: jpg or png")
      ->default_val(a->color_format)
      ->check(CLI::IsMember({"jpg", "png"}));
  sub->add_option("--fps", a->fps, "Frame rate of every camera")->default_val(a->fps);
  sub->add_option("--jitter-ms", a->jitter_ms,
                  "Capture time jitter, uniform +-ms per frame and camera")
      ->default_val(a->jitter_ms);
  sub->add_option("--offset-ms", a->offset_ms, "Camera i captures i * offset ms after camera 0")
      ->default_val(a->offset_ms);
  sub->add_option(
         "--perturb-rot-deg", a->perturb_rot_deg,
         "Rotation error of the written extrinsics, degrees (gt/rig.json keeps the true ones)")
      ->default_val(a->perturb_rot_deg);
  sub->add_option("--perturb-trans-m", a->perturb_trans_m,
                  "Translation error of the written extrinsics, metres")
      ->default_val(a->perturb_trans_m);
  sub->add_flag("--no-noise", a->no_noise,
                "Exact depth and colour (only range gating and quantization); fleet: exact Lidar "
                "ranges, no dropouts, "
                "no IMU/GPS/INS errors");
  sub->add_flag("--no-distortion", a->no_distortion, "Ideal pinhole depth cameras (presets)");
  sub->add_flag("--no-room", a->no_room, "Leave out the room: people in empty space");
  sub->add_option("--gt-mesh-every", a->gt_mesh_every,
                  "Write the people's GT meshes every n-th frame (0: never)")
      ->default_val(a->gt_mesh_every)
      ->check(CLI::NonNegativeNumber);
  sub->add_flag("--no-gt-images", a->no_gt_images,
                "Skip gt/ noise-free depth and body-index images");
  sub->add_flag("--no-progress", a->no_progress, "No progress bar");
  sub->add_option("--robots", a->robots, "fleet: robots on the road")
      ->default_val(a->robots)
      ->check(CLI::Range(1, 16));
  sub->add_option("--seconds", a->seconds, "fleet, terrain: simulated time in seconds")
      ->default_val(a->seconds)
      ->check(CLI::Range(0.1, 86400.0));
  sub->add_option("--camera-hz", a->camera_hz,
                  "fleet, terrain: frame rate of the three robot cameras (0: none)")
      ->default_val(a->camera_hz)
      ->check(CLI::Range(0.0, 30.0));
  sub->add_option("--speed", a->speed_mps, "fleet, terrain: mean driving speed in m/s")
      ->default_val(a->speed_mps)
      ->check(CLI::Range(0.5, 30.0));
  sub->add_option("--area", a->area_m2,
                  "floor: interior floor area of the rooms and the corridor, m^2")
      ->default_val(a->area_m2)
      ->check(CLI::Range(30.0, 2000.0));
  sub->add_flag("--no-imu", a->no_imu, "room, floor: no IMU samples (imu.csv)");
  OnRun(sub, [a] { return Run(*a); });
}

}  // namespace telemesh::app
