#include "telemesh/core/alignment.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include <random>
#include <vector>

#include "telemesh/core/transform.hpp"

namespace telemesh {
namespace {

std::vector<Eigen::Vector3d> Gaussian(int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) out.emplace_back(g(rng), g(rng), g(rng));
  return out;
}

TEST(Alignment, UmeyamaRecoversASimilarity) {
  const Transform3d T = Transform3d::FromAxisAngle({1, 2, 3}, 0.7, {0.5, -1, 2});
  const std::vector<Eigen::Vector3d> src = Gaussian(50, 1);
  std::vector<Eigen::Vector3d> dst;
  for (const Eigen::Vector3d& p : src) dst.push_back(2.5 * (T.R * p) + T.t);
  const SimilarityTransform s = Umeyama(src, dst, true);
  EXPECT_NEAR(s.s, 2.5, 1e-12);
  EXPECT_LT((s.R - T.R).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((s.t - T.t).norm(), 1e-12);
}

TEST(Alignment, RigidFitIgnoresScaleAndNeverReflects) {
  const Transform3d T = Transform3d::FromAxisAngle({0, 0, 1}, -1.2, {0.1, 0.2, 0.3});
  const std::vector<Eigen::Vector3d> src = Gaussian(20, 2);
  std::vector<Eigen::Vector3d> dst, mirrored;
  for (const Eigen::Vector3d& p : src) {
    dst.push_back(T.R * p + T.t);
    mirrored.emplace_back(-p.x(), p.y(), p.z());
  }
  const SimilarityTransform s = Umeyama(src, dst, false);
  EXPECT_EQ(s.s, 1.0);
  EXPECT_LT((s.R - T.R).cwiseAbs().maxCoeff(), 1e-12);
  // A mirror image has no rotation onto it: the fit stays a proper rotation.
  const SimilarityTransform m = Umeyama(src, mirrored, false);
  EXPECT_NEAR(m.R.determinant(), 1.0, 1e-9);
}

}  // namespace
}  // namespace telemesh
