// bench telepresence, calibration part: the acceptance for `telemesh calibrate`
// (from a 5 degree / 5 cm error of the believed rig to within 0.5 degree / 5 mm) on the simulated
// studio, for the calibration ball (registration/ball_target.hpp) and for ICP on the scene (seed
// 000 Algorithm 1 as printed, and our robust variant; registration/rig_calibration.hpp). Errors
// are each camera's pose relative to camera 0 against the true rig; the worst camera is reported.
#include <chrono>
#include <numbers>

#include <fmt/format.h>

#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/registration/ball_target.hpp"
#include "telemesh/registration/rig_calibration.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::harness {
namespace {

// Worst error over cameras 1.. of the pose relative to camera 0: degrees, metres.
std::pair<double, double> WorstRelativeError(const Rig& estimate, const Rig& truth) {
  double rot = 0, trans = 0;
  for (std::size_t i = 1; i < truth.size(); ++i) {
    const Transform3d e =
        estimate.sensors[0].T_rig_depth.Inverse() * estimate.sensors[i].T_rig_depth;
    const Transform3d t = truth.sensors[0].T_rig_depth.Inverse() * truth.sensors[i].T_rig_depth;
    rot = std::max(rot, RotationAngleRad(e, t) * 180.0 / std::numbers::pi);
    trans = std::max(trans, TranslationDistance(e, t));
  }
  return {rot, trans};
}

double CalibrationMsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

Status RunTelepresenceCalibration(const SuiteContext& ctx, BenchReport& report) {
  const SuiteOptions& options = ctx.options;
  const Parallel& pool = ctx.pool;
  const int frames = options.quick ? 30 : 150;
  for (const std::string rig : {"front-back", "ring3"}) {
    sim::StudioConfig config;
    config.rig = rig;
    config.color = sim::ColorMode::kNone;
    config.perturb_rot_deg = 5;
    config.perturb_trans_m = 0.05;
    // The ball: an empty studio, a 10 cm ball carried through it for `frames` frame sets.
    sim::StudioConfig ball = config;
    ball.people = 0;
    ball.ball_radius_m = 0.10;
    auto studio = sim::Studio::Create(ball, pool);
    if (!studio) return Unexpected(studio.error());
    const Rig truth = (*studio)->true_rig(), believed = (*studio)->rig();
    const std::string name = fmt::format("calibration/{}", rig);
    const auto [rot0, trans0] = WorstRelativeError(believed, truth);
    report.Add(name, "believed rig", "rot_error_deg", rot0, "deg");
    report.Add(name, "believed rig", "trans_error_mm", 1000 * trans0, "mm");
    registration::BallCalibrator calibrator(believed, {});
    FrameSet set;
    for (int i = 0; i < frames; ++i) {
      TELEMESH_RETURN_IF_ERROR((*studio)->Render(i, pool, set));
      calibrator.Add(set);
    }
    const auto t0 = std::chrono::steady_clock::now();
    auto solved = calibrator.Solve(pool);
    const double ms = CalibrationMsSince(t0);
    if (!solved) return Unexpected(solved.error());
    const auto [rot, trans] = WorstRelativeError(solved->rig, truth);
    report.Add(name, "telemesh (ball)", "rot_error_deg", rot, "deg");
    report.Add(name, "telemesh (ball)", "trans_error_mm", 1000 * trans, "mm");
    report.Add(name, "telemesh (ball)", "solve_ms", ms, "ms");
    report.Add(name, "telemesh (ball)", "ball_positions", solved->ball_positions, "positions");
    double rms = 0;
    for (const auto& c : solved->cameras) rms = std::max(rms, c.rms_after_m);
    report.Add(name, "telemesh (ball)", "centre_rms_mm", 1000 * rms, "mm");

    // ICP on the scene with the person, one frame set, both variants.
    auto scene = sim::Studio::Create(config, pool);
    if (!scene) return Unexpected(scene.error());
    TELEMESH_RETURN_IF_ERROR((*scene)->Render(0, pool, set));
    for (const auto method :
         {registration::CalibrationMethod::kPublished, registration::CalibrationMethod::kRobust}) {
      registration::RigCalibrationConfig rc;
      rc.method = method;
      registration::RigCalibrator icp(believed, rc);
      icp.Add(set, pool);
      const auto t1 = std::chrono::steady_clock::now();
      const auto s = icp.Solve(pool);
      const double icp_ms = CalibrationMsSince(t1);
      const auto [r, t] = WorstRelativeError(s.rig, truth);
      const std::string system = method == registration::CalibrationMethod::kPublished
                                     ? "seed-000 (Algorithm 1, scene ICP)"
                                     : "telemesh (robust scene ICP)";
      report.Add(name, system, "rot_error_deg", r, "deg");
      report.Add(name, system, "trans_error_mm", 1000 * t, "mm");
      report.Add(name, system, "solve_ms", icp_ms, "ms");
    }
    report.input()[name] = {{"profile", "kinect-v2"},
                            {"perturbation", "5 deg / 5 cm, every camera (PerturbRig, seed 1)"},
                            {"ball", {{"radius_m", 0.10}, {"frame_sets", frames}, {"people", 0}}},
                            {"scene_icp", {{"frame_sets", 1}, {"people", 1}, {"motion", "wave"}}}};
  }
  return {};
}

}  // namespace telemesh::harness
