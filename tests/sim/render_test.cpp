// The renderer against the geometry it draws: noise-free depth back-projects onto the GT mesh
// (exact point-to-triangle distance), and body-index labels agree with it.
#include <cmath>

#include <gtest/gtest.h>

#include "mesh_distance.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::sim {
namespace {

struct Check {
  std::size_t person = 0, background = 0;
  double max_person_dist = 0;
  std::size_t background_on_person = 0;
};

Check BackProject(const char* profile, bool distortion, Motion motion) {
  const Parallel pool(2);
  StudioConfig cfg;
  cfg.profile = profile;
  cfg.distortion = distortion;
  cfg.motion = motion;
  cfg.color = ColorMode::kNone;
  auto studio = Studio::Create(cfg, pool);
  EXPECT_TRUE(studio) << studio.error().ToString();
  FrameSet set;
  StudioTruth truth;
  EXPECT_TRUE((*studio)->Render(12, pool, set, &truth));
  const TriangleMesh& mesh = (*studio)->scene().people[0].posed;
  const testing::MeshDistance distance(mesh);
  Check c;
  for (std::size_t cam = 0; cam < truth.views.size(); ++cam) {
    const DepthView& v = truth.views[cam];
    const CameraModel& model = (*studio)->true_rig().sensors[cam].depth_camera;
    const Transform3d& T = truth.T_world_depth[cam];
    for (int y = 0; y < v.depth.height(); ++y) {
      for (int x = 0; x < v.depth.width(); ++x) {
        const float z = v.depth(x, y);
        if (!(z > 0)) continue;
        const Eigen::Vector3d p = T * model.Unproject(Eigen::Vector2d(x, y), z);
        // Every threshold below is under a centimetre; farther points need no exact distance.
        const double d = distance.Within(p, 1e-2);
        if (v.labels(x, y) == 0) {
          ++c.person;
          c.max_person_dist = std::max(c.max_person_dist, d);
        } else {
          EXPECT_EQ(v.labels(x, y), kBodyIndexNone);
          ++c.background;
          // Where the soles touch the floor, floor points are on the person's surface too.
          if (d < 5e-4 && std::abs(p.z()) > 1e-3) ++c.background_on_person;
        }
      }
    }
  }
  return c;
}

TEST(Render, NoiseFreeDepthLiesOnTheMeshWithinHalfAMillimetre) {
  const Check c = BackProject("kinect-v2", true, Motion::kWave);
  EXPECT_GT(c.person, 10000u);
  EXPECT_LT(c.max_person_dist, 5e-4)
      << "max distance of a person pixel to the GT mesh: " << c.max_person_dist;
}

TEST(Render, NoiseFreeDepthLiesOnTheMeshWithoutDistortion) {
  const Check c = BackProject("realsense-d435", false, Motion::kWalk);
  EXPECT_GT(c.person, 10000u);
  EXPECT_LT(c.max_person_dist, 5e-4);
}

TEST(Render, LabelsAgreeWithGeometry) {
  const Check c = BackProject("kinect-v2", true, Motion::kTalk);
  // Person pixels are on the mesh (above); background pixels are not (outside the floor contact).
  EXPECT_GT(c.background, 100000u);
  EXPECT_EQ(c.background_on_person, 0u);
  EXPECT_LT(c.max_person_dist, 5e-4);
}

TEST(Render, CullingAndClippingLeaveNoHolesInTheRoom) {
  // Inside a closed room every ray hits something: floor, walls, ceiling, furniture or the person
  // (clipped walls and ceiling cross the near plane here).
  const Parallel pool(1);
  StudioConfig cfg;
  cfg.rig = "ring4";
  cfg.color = ColorMode::kNone;
  auto studio = Studio::Create(cfg, pool);
  ASSERT_TRUE(studio);
  FrameSet set;
  StudioTruth truth;
  ASSERT_TRUE((*studio)->Render(0, pool, set, &truth));
  for (const DepthView& v : truth.views) {
    std::size_t holes = 0;
    for (float z : v.depth.pixels()) holes += z > 0 ? 0 : 1;
    // Only the rare silhouette pixels of a distorted camera that the visibility grid cannot decide
    // (render.hpp).
    EXPECT_LT(holes, v.depth.size() / 2000) << holes << " pixels without depth";
  }
}

}  // namespace
}  // namespace telemesh::sim
