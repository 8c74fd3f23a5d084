// telemesh calibrate INPUT --out rig.json: refines a rig's extrinsics from a capture by multi-view
// point-to-plane ICP (seed 000 Algorithm 1), or solves them from a calibration ball's centres
// (--target ball); docs/calibration.md. Reports the residuals.
#include <cstdio>
#include <numbers>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "open_source.hpp"
#include "progress.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/registration/ball_target.hpp"
#include "telemesh/registration/rig_calibration.hpp"

namespace telemesh::app {
namespace {

struct CalibrateArgs {
  std::string input, out, json, truth, method = "robust", target = "scene";
  int frames = 0, first = 0,
      every = 0;  // 0: the target's default (ICP: 1 set, every 10th; ball: all)
  registration::RigCalibrationConfig cfg;
  registration::BallTargetConfig ball;
};

Expected<std::unique_ptr<FrameSource>> Open(const std::string& spec) {
  io::SourceOptions so;
  so.load_color = false;
  return OpenAnySource(spec, Pool(), so);
}

// Pose of camera i relative to the reference camera.
Transform3d Relative(const Rig& rig, std::size_t ref, std::size_t i) {
  return rig.sensors[ref].T_rig_depth.Inverse() * rig.sensors[i].T_rig_depth;
}

// Camera i's pose relative to the reference camera against the truth, before and after.
struct TruthError {
  double rot_before_deg, trans_before_m, rot_after_deg, trans_after_m;
};
TruthError CompareWithTruth(const Rig& before, const Rig& after, const Rig& truth, std::size_t ref,
                            std::size_t i) {
  const auto error = [&](const Rig& r) {
    const Transform3d e = Relative(r, ref, i), t = Relative(truth, ref, i);
    return std::pair{RotationAngleRad(e, t) * 180.0 / std::numbers::pi, TranslationDistance(e, t)};
  };
  const auto [rb, tb] = error(before);
  const auto [ra, ta] = error(after);
  return {rb, tb, ra, ta};
}

// Adds truth_error_before / _after to a camera's JSON and prints the text line (json null: text).
void ReportTruth(const Rig& before, const Rig& after, const std::optional<Rig>& truth,
                 std::size_t ref, std::size_t i, nlohmann::json* j) {
  if (!truth || i == ref) return;
  const TruthError e = CompareWithTruth(before, after, *truth, ref, i);
  if (j) {
    (*j)["truth_error_before"] = {{"rot_deg", e.rot_before_deg},
                                  {"trans_mm", 1000 * e.trans_before_m}};
    (*j)["truth_error_after"] = {{"rot_deg", e.rot_after_deg},
                                 {"trans_mm", 1000 * e.trans_after_m}};
    return;
  }
  std::printf(
      "  against --truth (relative to camera %zu): %.3f deg, %.1f mm -> %.3f deg, %.2f mm\n", ref,
      e.rot_before_deg, 1000 * e.trans_before_m, e.rot_after_deg, 1000 * e.trans_after_m);
}

nlohmann::json ResidualJson(const registration::AlignmentResiduals& r) {
  return {{"rms_mm", 1000 * r.rms_m},
          {"mean_abs_mm", 1000 * r.mean_abs_m},
          {"inlier_fraction", r.inlier_fraction},
          {"pairs", r.correspondences}};
}

// --target ball: solve from the ball's centres and report per camera what was found and kept.
int ReportBall(const CalibrateArgs& a, const Rig& rig, const std::optional<Rig>& truth, int used,
               const registration::BallCalibrator& calibrator) {
  auto solved = calibrator.Solve(Pool());
  if (!solved) {
    return Fail(Error{solved.error().code, fmt::format("{}: {}", a.input, solved.error().message)});
  }
  const registration::BallCalibrator::Solution& s = *solved;
  for (const std::string& w : s.warnings) spdlog::warn("calibrate: {}", w);
  if (!a.out.empty()) {
    if (Status st = io::WriteRigJson(a.out, s.rig); !st) return Fail(st.error());
  }
  const auto ref = static_cast<std::size_t>(a.cfg.reference);
  nlohmann::json cams = nlohmann::json::array();
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const auto& c = s.cameras[i];
    nlohmann::json j = {{"name", rig.sensors[i].name},
                        {"ball_detections", c.detections},
                        {"ball_used", c.used},
                        {"ball_fit_rms_mm", 1000 * c.mean_fit_rms_m},
                        {"ball_free_radius_mm", 1000 * c.mean_free_radius_m},
                        {"centre_rms_before_mm", 1000 * c.rms_before_m},
                        {"centre_rms_after_mm", 1000 * c.rms_after_m},
                        {"correction_rot_deg", c.correction_rot_deg},
                        {"correction_trans_mm", 1000 * c.correction_trans_m}};
    ReportTruth(rig, s.rig, truth, ref, i, &j);
    cams.push_back(std::move(j));
  }
  const nlohmann::json doc = {{"input", a.input},
                              {"out", a.out},
                              {"target", "ball"},
                              {"ball_radius_m", a.ball.radius_m},
                              {"frames", used},
                              {"skipped_skew", s.skipped_skew},
                              {"ball_positions", s.ball_positions},
                              {"spread_m", {s.spread_m[0], s.spread_m[1], s.spread_m[2]}},
                              {"warnings", s.warnings},
                              {"cameras", cams}};
  if (!a.json.empty()) return WriteJson(doc, a.json);
  std::printf(
      "%s: %d frame set(s) (%d skipped for capture-time spread), ball of radius %.1f mm at %d "
      "positions seen by two or more cameras, spread %.2f / %.2f / %.2f m\n",
      a.input.c_str(), used, s.skipped_skew, 1000 * a.ball.radius_m, s.ball_positions,
      s.spread_m[0], s.spread_m[1], s.spread_m[2]);
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const auto& c = s.cameras[i];
    std::printf(
        "camera %zu (%s): ball found %d times, %d kept (fit %.2f mm RMS, free radius %.1f mm); "
        "centres disagree %.2f mm RMS -> %.2f mm; correction %.3f deg, %.1f mm\n",
        i, rig.sensors[i].name.c_str(), c.detections, c.used, 1000 * c.mean_fit_rms_m,
        1000 * c.mean_free_radius_m, 1000 * c.rms_before_m, 1000 * c.rms_after_m,
        c.correction_rot_deg, 1000 * c.correction_trans_m);
    ReportTruth(rig, s.rig, truth, ref, i, nullptr);
  }
  if (!a.out.empty()) std::printf("wrote %s\n", a.out.c_str());
  return kExitOk;
}

int Run(CalibrateArgs& a) {
  a.cfg.method = a.method == "published" ? registration::CalibrationMethod::kPublished
                                         : registration::CalibrationMethod::kRobust;
  auto source = Open(a.input);
  if (!source) return Fail(source.error());
  const Rig& rig = (*source)->rig();
  if (rig.size() < 2) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("{}: the rig has {} camera(s); calibration needs two or more",
                                  a.input, rig.size())});
  }
  if (a.cfg.reference < 0 || static_cast<std::size_t>(a.cfg.reference) >= rig.size()) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("--reference {}: the rig has cameras 0 to {}", a.cfg.reference,
                                  rig.size() - 1)});
  }
  std::optional<Rig> truth;
  if (!a.truth.empty()) {
    auto t = io::ReadRigJson(a.truth);
    if (!t) return Fail(t.error());
    if (t->size() != rig.size()) {
      return Fail(Error{
          ErrorCode::kInvalidArgument,
          fmt::format("--truth {}: {} cameras, the input has {}", a.truth, t->size(), rig.size())});
    }
    truth = std::move(*t);
  }

  const bool ball = a.target == "ball";
  const int frames = a.frames > 0 ? a.frames : ball ? 1000 : 1;
  const int every = a.every > 0 ? a.every : ball ? 1 : 10;
  registration::RigCalibrator calibrator(rig, a.cfg);
  a.ball.reference = a.cfg.reference;
  registration::BallCalibrator ball_calibrator(rig, a.ball);
  FrameSet set;
  int used = 0;
  {
    Progress progress("calibrate: reading frame sets", a.frames, frames > 1);
    for (std::int64_t index = 0; used < frames; ++index) {
      auto more = (*source)->Next(set);
      if (!more) return Fail(more.error());
      if (!*more) break;
      if (index < a.first || (index - a.first) % every != 0) continue;
      if (ball) {
        ball_calibrator.Add(set);
      } else {
        calibrator.Add(set, Pool());
      }
      progress.Update(++used);
    }
    progress.Finish();
  }
  if (used == 0) {
    return Fail(Error{ErrorCode::kInvalidArgument,
                      fmt::format("{}: no frame set at --first {}", a.input, a.first)});
  }
  const auto ref = static_cast<std::size_t>(a.cfg.reference);
  if (ball) return ReportBall(a, rig, truth, used, ball_calibrator);
  const registration::RigCalibrator::Solution s = calibrator.Solve(Pool());
  if (!a.out.empty()) {
    if (Status st = io::WriteRigJson(a.out, s.rig); !st) return Fail(st.error());
  }

  nlohmann::json cams = nlohmann::json::array();
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const registration::CameraResiduals& c = s.result.cameras[i];
    nlohmann::json j = {{"name", rig.sensors[i].name},
                        {"points", s.points[i]},
                        {"before", ResidualJson(c.before)},
                        {"after", ResidualJson(c.after)},
                        {"correction_rot_deg", c.correction_rot_deg},
                        {"correction_trans_mm", 1000 * c.correction_trans_m}};
    ReportTruth(rig, s.rig, truth, ref, i, &j);
    cams.push_back(std::move(j));
  }
  const nlohmann::json doc = {{"input", a.input},
                              {"out", a.out},
                              {"method", a.method},
                              {"frames", used},
                              {"rounds", s.result.rounds},
                              {"converged", s.result.converged},
                              {"round_error_mm",
                               [&] {
                                 std::vector<double> v;
                                 for (double e : s.result.round_error) v.push_back(1000 * e);
                                 return v;
                               }()},
                              {"cameras", cams}};
  if (!a.json.empty()) return WriteJson(doc, a.json);
  std::printf("%s: %d frame set(s), method %s, %d round(s), %s\n", a.input.c_str(), used,
              a.method.c_str(), s.result.rounds,
              s.result.converged ? "converged (tau rule)" : "stopped at --max-rounds");
  for (std::size_t i = 0; i < rig.size(); ++i) {
    const registration::CameraResiduals& c = s.result.cameras[i];
    std::printf(
        "camera %zu (%s): %zu points; residual %.2f mm RMS, %.1f %% paired -> %.2f mm, %.1f %%; "
        "correction %.3f deg, %.1f mm\n",
        i, rig.sensors[i].name.c_str(), s.points[i], 1000 * c.before.rms_m,
        100 * c.before.inlier_fraction, 1000 * c.after.rms_m, 100 * c.after.inlier_fraction,
        c.correction_rot_deg, 1000 * c.correction_trans_m);
    ReportTruth(rig, s.rig, truth, ref, i, nullptr);
  }
  if (!a.out.empty()) std::printf("wrote %s\n", a.out.c_str());
  return kExitOk;
}

}  // namespace

void RegisterCalibrate(CLI::App& app) {
  auto a = std::make_shared<CalibrateArgs>();
  CLI::App* sub = app.add_subcommand(
      "calibrate",
      "Refine a rig's extrinsics from a capture by multi-view point-to-plane ICP (seed 000 "
      "Algorithm 1), or solve them from a ball carried through the volume (--target ball), and "
      "report residuals");
  sub->add_option("input", a->input, "Capture: a rig folder or any dataset folder, or a sim:// URL")
      ->required();
  sub->add_option("--out", a->out, "Write the refined rig.json here (default: none)");
  sub->add_option("--target", a->target,
                  "scene: align the scene itself by ICP; ball: a ball carried through the volume "
                  "(docs/calibration.md)")
      ->default_val(a->target)
      ->check(CLI::IsMember({"scene", "ball"}));
  sub->add_option("--ball-radius", a->ball.radius_m,
                  "The ball's radius in metres, for --target ball (measure it: an error of e moves "
                  "facing cameras about 2.6 e apart)")
      ->default_val(a->ball.radius_m)
      ->check(CLI::Range(0.02, 0.5));
  sub->add_option("--frames", a->frames,
                  "Frame sets to use (0: 1 for ICP, all for --target ball, up to 1000)")
      ->default_val(a->frames)
      ->check(CLI::Range(0, 1000));
  sub->add_option("--first", a->first, "Index of the first frame set used")
      ->default_val(a->first)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--every", a->every,
                  "Step between the frame sets used (0: 10 for ICP, 1 for --target ball)")
      ->default_val(a->every)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--method", a->method,
                  "robust (reference fixed, Tukey kernel, coarse to fine) or published (seed 000)")
      ->default_val(a->method)
      ->check(CLI::IsMember({"robust", "published"}));
  sub->add_option("--voxel", a->cfg.voxel_m,
                  "Voxel size of the downsampled clouds, metres (0: none)")
      ->default_val(a->cfg.voxel_m)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--stride", a->cfg.stride, "Use every n-th depth pixel in x and y")
      ->default_val(a->cfg.stride)
      ->check(CLI::Range(1, 64));
  sub->add_option("--tau", a->cfg.tau,
                  "Stop when the summed mean error changes by less than this fraction")
      ->default_val(a->cfg.tau)
      ->check(CLI::PositiveNumber);
  sub->add_option("--max-rounds", a->cfg.max_rounds, "Rounds of Algorithm 1 at most")
      ->default_val(a->cfg.max_rounds)
      ->check(CLI::Range(1, 1000));
  sub->add_option("--max-iterations", a->cfg.max_iterations, "ICP iterations per camera and round")
      ->default_val(a->cfg.max_iterations)
      ->check(CLI::Range(1, 1000));
  sub->add_option("--max-distance", a->cfg.max_distance_m,
                  "First (published: only) correspondence distance, metres")
      ->default_val(a->cfg.max_distance_m)
      ->check(CLI::PositiveNumber);
  sub->add_option("--min-distance", a->cfg.min_distance_m,
                  "Last correspondence distance of the robust method, metres")
      ->default_val(a->cfg.min_distance_m)
      ->check(CLI::PositiveNumber);
  sub->add_option("--reference", a->cfg.reference, "Camera held fixed (robust method)")
      ->default_val(a->cfg.reference)
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--prior", a->cfg.prior_ratio,
                  "Robust method: pull towards the believed extrinsics, as a fraction of the "
                  "strongest constraint (0: none)")
      ->default_val(a->cfg.prior_ratio)
      ->check(CLI::NonNegativeNumber);
  sub->add_flag(
      "--background-only", a->cfg.background_only,
      "Use only pixels the mask calls background (leave out moving people; default: off)");
  sub->add_option("--truth", a->truth,
                  "A true rig.json (e.g. the simulator's gt/rig.json): report the error against it "
                  "(default: none)");
  sub->add_option("--json", a->json,
                  "Write the report as JSON to this file ('-' = stdout; default: text)");
  OnRun(sub, [a] { return Run(*a); });
}

}  // namespace telemesh::app
