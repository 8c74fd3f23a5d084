// The keyframe pose graph: a loop with drift injected into its odometry is pulled back onto the
// true poses by one loop edge, and a wrong loop edge marked robust bends it far less than a
// trusted one would.
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "telemesh/tracking/pose_graph.hpp"

namespace telemesh::tracking {
namespace {

// Camera poses on a 2 m radius circle, looking outwards, slightly bobbing.
std::vector<Transform3d> Circle(int n) {
  std::vector<Transform3d> T(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    T[static_cast<std::size_t>(i)] = Transform3d::FromAxisAngle(
        Eigen::Vector3d::UnitZ(), a,
        Eigen::Vector3d(2 * std::cos(a), 2 * std::sin(a), 0.1 * std::sin(3 * a)));
  }
  return T;
}

double MaxError(const PoseGraph& g, const std::vector<Transform3d>& truth) {
  double worst = 0;
  for (std::size_t i = 0; i < truth.size(); ++i)
    worst = std::max(worst, TranslationDistance(g.pose(static_cast<int>(i)), truth[i]));
  return worst;
}

registration::Matrix6d Information(double sigma_m, double sigma_rad) {
  registration::Matrix6d I = registration::Matrix6d::Zero();
  I.diagonal() << 1 / (sigma_rad * sigma_rad), 1 / (sigma_rad * sigma_rad),
      1 / (sigma_rad * sigma_rad), 1 / (sigma_m * sigma_m), 1 / (sigma_m * sigma_m),
      1 / (sigma_m * sigma_m);
  return I;
}

// Odometry with a yaw bias of 0.4 deg per step and 3 mm noise: the chained poses drift.
PoseGraph Drifted(const std::vector<Transform3d>& truth, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, 0.003);
  PoseGraph g;
  g.AddNode(truth[0]);
  const Transform3d bias = Transform3d::FromAxisAngle(
      Eigen::Vector3d::UnitZ(), 0.4 * std::numbers::pi / 180, Eigen::Vector3d::Zero());
  for (std::size_t i = 1; i < truth.size(); ++i) {
    Transform3d Z = truth[i - 1].Inverse() * truth[i];
    Z = Z * bias;
    Z.t += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    g.AddNode(g.pose(static_cast<int>(i) - 1) * Z);
    g.AddEdge({static_cast<int>(i) - 1, static_cast<int>(i), Z, Information(0.01, 0.01), false});
  }
  return g;
}

TEST(PoseGraph, LoopEdgeRemovesInjectedDrift) {
  const std::vector<Transform3d> truth = Circle(40);
  std::mt19937 rng(7);
  PoseGraph g = Drifted(truth, rng);
  const double before = MaxError(g, truth);
  const int last = static_cast<int>(truth.size()) - 1;
  // The revisit: the last keyframe measured from the first, exactly.
  g.AddEdge({0, last, truth[0].Inverse() * truth[static_cast<std::size_t>(last)],
             Information(0.005, 0.005), false});
  const PoseGraphResult r = g.Optimise();
  const double after = MaxError(g, truth);
  std::printf(
      "pose graph, 40 nodes: max error %.1f mm before, %.1f mm after (cost %.1f -> %.3f, "
      "%d iterations)\n",
      before * 1e3, after * 1e3, r.initial_cost, r.final_cost, r.iterations);
  EXPECT_GT(before, 0.3);  // the bias drifts the loop's end by decimetres
  // The bias is not noise: the optimum spreads it over the loop, within a few centimetres.
  EXPECT_LT(after, 0.06);
  EXPECT_LT(after, before / 8);
  EXPECT_LT(r.final_cost, r.initial_cost / 20);
  EXPECT_EQ(TranslationDistance(g.pose(0), truth[0]), 0.0);  // node 0 is held fixed
}

TEST(PoseGraph, RobustLoopEdgeLimitsAWrongMatch) {
  const std::vector<Transform3d> truth = Circle(40);
  std::mt19937 rng(3);
  // No bias: the odometry is good; one loop edge claims node 20 sits 0.5 m from where it is.
  PoseGraph trusted, robust;
  for (PoseGraph* g : {&trusted, &robust}) {
    g->AddNode(truth[0]);
    for (std::size_t i = 1; i < truth.size(); ++i) {
      const Transform3d Z = truth[i - 1].Inverse() * truth[i];
      g->AddNode(g->pose(static_cast<int>(i) - 1) * Z);
      g->AddEdge({static_cast<int>(i) - 1, static_cast<int>(i), Z, Information(0.01, 0.01), false});
    }
    Transform3d wrong = truth[0].Inverse() * truth[20];
    wrong.t += Eigen::Vector3d(0.5, 0, 0);
    g->AddEdge({0, 20, wrong, Information(0.01, 0.01), g == &robust});
    g->Optimise();
  }
  const double e_trusted = MaxError(trusted, truth), e_robust = MaxError(robust, truth);
  std::printf("wrong loop edge of 0.5 m: max error %.1f mm trusted, %.1f mm robust\n",
              e_trusted * 1e3, e_robust * 1e3);
  EXPECT_GT(e_trusted, 0.3);             // trusted, it drags node 20 and everything after it
  EXPECT_LT(e_robust, 0.5 * e_trusted);  // measured: 196 mm against 521 mm
}

TEST(PoseGraph, ResidualIsZeroOnTheMeasurement) {
  const Transform3d a = Transform3d::FromAxisAngle(Eigen::Vector3d(1, 2, 3).normalized(), 0.7,
                                                   Eigen::Vector3d(0.1, -2, 3));
  const Transform3d b =
      Transform3d::FromAxisAngle(Eigen::Vector3d(0, 1, 0), -0.3, Eigen::Vector3d(1, 1, 1));
  EXPECT_LT(PoseGraphResidual(a, b, a.Inverse() * b).norm(), 1e-12);
  EXPECT_GT(PoseGraphResidual(a, b, Transform3d()).norm(), 0.1);
}

}  // namespace
}  // namespace telemesh::tracking
