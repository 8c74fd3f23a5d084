#include "telemesh/core/transform.hpp"

#include <gtest/gtest.h>

namespace telemesh {
namespace {

Transform3d Pose(double ax, double ay, double az, double angle, double tx, double ty, double tz) {
  return Transform3d::FromAxisAngle({ax, ay, az}, angle, {tx, ty, tz});
}

TEST(Transform, InverseUndoesTheTransform) {
  const Transform3d T_a_b = Pose(0.3, -1, 0.2, 1.1, 0.5, -2, 3);
  const Transform3d I = T_a_b * T_a_b.Inverse();
  EXPECT_LT((I.ToMatrix() - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
  const Eigen::Vector3d p_b(0.1, 0.2, 0.3);
  EXPECT_LT((T_a_b.Inverse() * (T_a_b * p_b) - p_b).norm(), 1e-15);
}

TEST(Transform, CompositionChainsFrames) {
  const Transform3d T_world_rig = Pose(0, 0, 1, 0.5, 1, 2, 0);
  const Transform3d T_rig_cam = Pose(1, 0, 0, -0.25, 0, 0.1, 1.1);
  const Transform3d T_world_cam = T_world_rig * T_rig_cam;
  const Eigen::Vector3d p_cam(0.3, -0.2, 2.0);
  EXPECT_LT((T_world_cam * p_cam - T_world_rig * (T_rig_cam * p_cam)).norm(), 1e-14);
  // Matches 4x4 matrix multiplication.
  EXPECT_LT((T_world_cam.ToMatrix() - T_world_rig.ToMatrix() * T_rig_cam.ToMatrix())
                .cwiseAbs()
                .maxCoeff(),
            1e-14);
  // (AB)^-1 = B^-1 A^-1
  const Transform3d lhs = T_world_cam.Inverse();
  const Transform3d rhs = T_rig_cam.Inverse() * T_world_rig.Inverse();
  EXPECT_LT((lhs.ToMatrix() - rhs.ToMatrix()).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(Transform, CompositionIsAssociative) {
  const Transform3d A = Pose(1, 2, 3, 0.7, 1, 0, 0), B = Pose(-1, 0, 1, 2.0, 0, 1, 0),
                    C = Pose(0, 1, 0, -1, 0, 0, 1);
  EXPECT_LT((((A * B) * C).ToMatrix() - (A * (B * C)).ToMatrix()).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(Transform, RotateIgnoresTranslation) {
  const Transform3d T = Pose(0, 0, 1, M_PI / 2, 5, 5, 5);
  EXPECT_LT((T.Rotate({1, 0, 0}) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
}

TEST(Transform, QuaternionRoundTrip) {
  const Transform3d T = Pose(0.2, 0.3, -0.9, 2.5, 1, 2, 3);
  const Transform3d U = Transform3d::FromQuaternion(T.Quaternion(), T.t);
  EXPECT_LT((T.ToMatrix() - U.ToMatrix()).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(Transform, RotationAngleAndDistance) {
  const Transform3d A = Pose(0, 1, 0, 0.1, 0, 0, 0);
  const Transform3d B = A * Pose(1, 1, 0, 0.05, 0.03, 0.04, 0);
  EXPECT_NEAR(RotationAngleRad(A, B), 0.05, 1e-12);
  EXPECT_NEAR(RotationAngleRad(A, A), 0.0, 1e-12);
  EXPECT_NEAR(TranslationDistance(Transform3d::Identity(), Pose(1, 0, 0, 0, 0.03, 0.04, 0)), 0.05,
              1e-15);
}

TEST(Transform, FromMatrixCheckedRefusesNonRigidMatrices) {
  Eigen::Matrix4d m = Pose(1, 0, 0, 0.3, 1, 2, 3).ToMatrix();
  EXPECT_TRUE(Transform3d::FromMatrixChecked(m));
  Eigen::Matrix4d scaled = m;
  scaled.topLeftCorner<3, 3>() *= 1.01;
  auto r = Transform3d::FromMatrixChecked(scaled);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("not orthonormal"), std::string::npos) << r.error().message;
  Eigen::Matrix4d mirror = m;
  mirror.col(0) *= -1;
  ASSERT_FALSE(Transform3d::FromMatrixChecked(mirror));
  EXPECT_EQ(Transform3d::FromMatrixChecked(mirror).error().message,
            "rotation has determinant -1 (a reflection, not a rotation)");
  Eigen::Matrix4d last = m;
  last(3, 0) = 0.5;
  EXPECT_EQ(Transform3d::FromMatrixChecked(last).error().message,
            "last row is (0.5 0 0 1), not (0 0 0 1)");
}

TEST(Transform, FloatCastKeepsPrecision) {
  const Transform3d T = Pose(0.2, 0.3, -0.9, 2.5, 1, 2, 3);
  const Transform3f Tf = T.cast<float>();
  const Eigen::Vector3f p(0.5f, -1.0f, 2.0f);
  EXPECT_LT((Tf * p - (T * p.cast<double>()).cast<float>()).norm(), 1e-5f);
}

}  // namespace
}  // namespace telemesh
