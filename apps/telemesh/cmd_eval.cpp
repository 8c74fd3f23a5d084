// telemesh eval mesh PRED GT | telemesh eval trajectory EST REF: the accuracy metrics for anyone's
// files.
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/eval/trajectory_metrics.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/obj.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/source.hpp"
#include "telemesh/io/trajectory.hpp"

namespace telemesh::app {
namespace {

struct MeshArgs {
  std::string prediction, reference, json;
  double threshold_m = 0.01;
  std::size_t samples = 200000;
  std::uint64_t seed = 1;
};

struct TrajectoryArgs {
  std::string estimate, reference, json;
  double max_dt_s = 0.02;
  std::string alignment = "rigid";
  int delta = 1;
};

// PLY, OBJ or GLB by extension.
Expected<TriangleMesh> ReadMesh(const std::string& path) {
  const std::string ext = std::filesystem::path(path).extension().string();
  TriangleMesh mesh;
  if (ext == ".obj" || ext == ".OBJ") {
    TELEMESH_ASSIGN_OR_RETURN(io::ObjData obj, io::ReadObj(path));
    mesh = std::move(obj.mesh);
  } else if (ext == ".glb" || ext == ".GLB") {
    TELEMESH_ASSIGN_OR_RETURN(io::GltfMesh glb, io::ReadGlb(path));
    mesh = std::move(glb.mesh);
  } else {
    TELEMESH_ASSIGN_OR_RETURN(io::PlyData ply, io::ReadPly(path));
    mesh = std::move(ply.mesh);
  }
  if (mesh.triangles.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, path + ": has no triangles (a mesh is needed)");
  }
  return mesh;
}

int RunMesh(const MeshArgs& a) {
  auto pred = ReadMesh(a.prediction);
  if (!pred) return Fail(pred.error());
  auto ref = ReadMesh(a.reference);
  if (!ref) return Fail(ref.error());
  eval::SurfaceMetricsConfig cfg;
  cfg.samples = a.samples;
  cfg.seed = a.seed;
  cfg.thresholds_m = {a.threshold_m};
  const eval::SurfaceMetrics m = eval::CompareMeshes(*pred, *ref, cfg, Pool());
  const eval::ThresholdScores& s = m.scores[0];
  const nlohmann::json doc = {{"prediction", a.prediction},
                              {"reference", a.reference},
                              {"samples", a.samples},
                              {"threshold_m", a.threshold_m},
                              {"precision", s.precision},
                              {"recall", s.recall},
                              {"fscore", s.fscore},
                              {"chamfer_mm", 1000 * m.chamfer_m},
                              {"accuracy_mm", 1000 * m.accuracy_mean_m},
                              {"accuracy_median_mm", 1000 * m.accuracy_median_m},
                              {"accuracy_p90_mm", 1000 * m.accuracy_p90_m},
                              {"completeness_mm", 1000 * m.completeness_mean_m},
                              {"completeness_median_mm", 1000 * m.completeness_median_m},
                              {"completeness_p90_mm", 1000 * m.completeness_p90_m}};
  if (!a.json.empty()) return WriteJson(doc, a.json);
  std::printf("accuracy      %.3f mm mean, %.3f median, %.3f p90 (prediction -> reference)\n",
              1000 * m.accuracy_mean_m, 1000 * m.accuracy_median_m, 1000 * m.accuracy_p90_m);
  std::printf("completeness  %.3f mm mean, %.3f median, %.3f p90 (reference -> prediction)\n",
              1000 * m.completeness_mean_m, 1000 * m.completeness_median_m,
              1000 * m.completeness_p90_m);
  std::printf("chamfer       %.3f mm\n", 1000 * m.chamfer_m);
  std::printf("at %.1f mm    precision %.4f, recall %.4f, F-score %.4f\n", 1000 * a.threshold_m,
              s.precision, s.recall, s.fscore);
  return kExitOk;
}

std::vector<eval::TimedPose> ToEval(const std::vector<io::TimedPose>& poses) {
  std::vector<eval::TimedPose> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({static_cast<double>(p.t_ns) * 1e-9, p.T_world_cam});
  return out;
}

// A TUM file, or any dataset folder whose source carries ground-truth poses.
Expected<std::vector<eval::TimedPose>> ReadReference(const std::string& path) {
  if (!std::filesystem::is_directory(path)) {
    TELEMESH_ASSIGN_OR_RETURN(auto poses, io::ReadTumTrajectory(path));
    return ToEval(poses);
  }
  TELEMESH_ASSIGN_OR_RETURN(auto source, io::OpenSource(path));
  const Transform3d T_rig_cam = source->rig().sensors.at(0).T_rig_depth;
  std::vector<eval::TimedPose> out;
  FrameSet set;
  while (true) {
    TELEMESH_ASSIGN_OR_RETURN(bool more, source->Next(set));
    if (!more) break;
    if (set.T_world_rig_gt)
      out.push_back({static_cast<double>(set.t_ns) * 1e-9, *set.T_world_rig_gt * T_rig_cam});
  }
  if (out.empty())
    return MakeError(ErrorCode::kNotFound, path + ": the dataset has no ground-truth poses");
  return out;
}

int RunTrajectory(const TrajectoryArgs& a) {
  auto est = io::ReadTumTrajectory(a.estimate);
  if (!est) return Fail(est.error());
  auto ref = ReadReference(a.reference);
  if (!ref) return Fail(ref.error());
  eval::TrajectoryConfig cfg;
  cfg.max_time_difference_s = a.max_dt_s;
  cfg.rpe_delta_frames = a.delta;
  cfg.alignment = a.alignment == "none"   ? eval::Alignment::kNone
                  : a.alignment == "sim3" ? eval::Alignment::kSimilarity
                                          : eval::Alignment::kRigid;
  const auto estimate = ToEval(*est);
  auto m = eval::CompareTrajectories(estimate, *ref, cfg);
  if (!m) return Fail(m.error().WithContext(a.estimate));
  const nlohmann::json doc = {{"estimate", a.estimate},
                              {"reference", a.reference},
                              {"matched", m->matched},
                              {"alignment", a.alignment},
                              {"ate_rmse_m", m->ate_rmse_m},
                              {"ate_mean_m", m->ate_mean_m},
                              {"ate_median_m", m->ate_median_m},
                              {"ate_max_m", m->ate_max_m},
                              {"rpe_trans_m", m->rpe_trans_rmse_m},
                              {"rpe_rot_deg", m->rpe_rot_rmse_deg},
                              {"rpe_delta_frames", a.delta},
                              {"scale", m->scale}};
  if (!a.json.empty()) return WriteJson(doc, a.json);
  std::printf("matched poses  %zu\n", m->matched);
  std::printf("ATE            %.4f m RMSE (mean %.4f, median %.4f, max %.4f), %s alignment\n",
              m->ate_rmse_m, m->ate_mean_m, m->ate_median_m, m->ate_max_m, a.alignment.c_str());
  std::printf("RPE            %.4f m, %.3f deg RMSE over %d frame(s)\n", m->rpe_trans_rmse_m,
              m->rpe_rot_rmse_deg, a.delta);
  return kExitOk;
}

}  // namespace

void RegisterEval(CLI::App& app) {
  CLI::App* eval = app.add_subcommand("eval", "Accuracy metrics for meshes and trajectories");
  eval->require_subcommand(1);

  auto m = std::make_shared<MeshArgs>();
  CLI::App* mesh = eval->add_subcommand("mesh",
                                        "Accuracy, completeness, Chamfer and F-score of a mesh "
                                        "against a reference mesh (exact distances "
                                        "from uniform surface samples to the other surface)");
  mesh->add_option("prediction", m->prediction, "Reconstructed mesh (PLY, OBJ or GLB)")->required();
  mesh->add_option("reference", m->reference, "Reference mesh (PLY, OBJ or GLB)")->required();
  mesh->add_option("--threshold", m->threshold_m, "F-score distance threshold in metres")
      ->default_val(0.01)
      ->check(CLI::PositiveNumber);
  mesh->add_option("--samples", m->samples, "Surface samples drawn on each mesh")
      ->default_val(200000);
  mesh->add_option("--seed", m->seed, "Sampling seed")->default_val(1);
  mesh->add_option("--json", m->json,
                   "Write the results as JSON to this file ('-' = stdout; default: text)");
  OnRun(mesh, [m] { return RunMesh(*m); });

  auto t = std::make_shared<TrajectoryArgs>();
  CLI::App* traj = eval->add_subcommand(
      "trajectory", "ATE and RPE of an estimated trajectory (TUM format) against a reference");
  traj->add_option("estimate", t->estimate,
                   "Estimated trajectory, TUM format (t tx ty tz qx qy qz qw)")
      ->required();
  traj->add_option("reference", t->reference,
                   "Reference: a TUM trajectory file or a dataset folder with poses")
      ->required();
  traj->add_option("--max-dt", t->max_dt_s,
                   "Largest timestamp difference for matching poses, seconds")
      ->default_val(0.02);
  traj->add_option("--align", t->alignment, "Alignment before ATE")
      ->default_val("rigid")
      ->check(CLI::IsMember({"none", "rigid", "sim3"}));
  traj->add_option("--delta", t->delta, "RPE frame offset")
      ->default_val(1)
      ->check(CLI::PositiveNumber);
  traj->add_option("--json", t->json,
                   "Write the results as JSON to this file ('-' = stdout; default: text)");
  OnRun(traj, [t] { return RunTrajectory(*t); });
}

}  // namespace telemesh::app
