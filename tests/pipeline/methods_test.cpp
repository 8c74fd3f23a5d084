// Every surface method on the simulated studio (Kinect v2 front/back, noise on, wave), against the
// person's exact surface: the part the cameras see, and where the mesh lies.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/eval/visibility.hpp"
#include "telemesh/meshing/stitch.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::pipeline {
namespace {

struct Expect {
  SurfaceMethod method;
  float voxel_m;
  double max_accuracy_median_m;  // prediction -> truth
  double min_fscore_1cm_visible;
  HoppeNormals normals = HoppeNormals::kGrid;
};

class StudioMethods : public ::testing::TestWithParam<Expect> {
 protected:
  static void SetUpTestSuite() {
    pool_ = new Parallel(2);
    auto studio = sim::Studio::Create({}, *pool_);
    ASSERT_TRUE(studio.has_value()) << studio.error().message;
    studio_ = studio->release();
    set_ = new FrameSet;
    truth_ = new sim::StudioTruth;
    ASSERT_TRUE(studio_->Render(30, *pool_, *set_, truth_).has_value());
    const TriangleMesh& person = studio_->scene().people[0].posed;
    std::vector<eval::ReferenceView> views;
    for (std::size_t i = 0; i < studio_->true_rig().size(); ++i) {
      views.push_back({&studio_->true_rig().sensors[i].depth_camera, truth_->T_world_depth[i],
                       &truth_->views[i].depth, &truth_->views[i].labels, 0});
    }
    visible_ = new TriangleMesh(eval::VisibleSubmesh(person, views));
  }
  static void TearDownTestSuite() {
    delete visible_;
    delete truth_;
    delete set_;
    delete studio_;
    delete pool_;
  }
  static Parallel* pool_;
  static sim::Studio* studio_;
  static FrameSet* set_;
  static sim::StudioTruth* truth_;
  static TriangleMesh* visible_;
};
Parallel* StudioMethods::pool_ = nullptr;
sim::Studio* StudioMethods::studio_ = nullptr;
FrameSet* StudioMethods::set_ = nullptr;
sim::StudioTruth* StudioMethods::truth_ = nullptr;
TriangleMesh* StudioMethods::visible_ = nullptr;

TEST_P(StudioMethods, MeshLiesOnThePersonAndCoversWhatTheCamerasSee) {
  const Expect& e = GetParam();
  CaptureConfig config;
  config.method = e.method;
  config.voxel_m = e.voxel_m;
  config.hoppe_normals = e.normals;
  if (e.method == SurfaceMethod::kOccupancy) config.cleanup.taubin_iterations = 5;
  CapturePipeline pipeline(studio_->rig(), config);
  const CaptureResult r = pipeline.Process(*set_, *pool_);
  EXPECT_EQ(r.cameras_used, 2u);
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  ASSERT_GT(r.mesh.num_triangles(), 5000u);
  ASSERT_TRUE(r.mesh.Validate().has_value());
  // What other tools need (a GLB validator, a ray-casting scene): every vertex used by a triangle
  // and with a unit normal, no triangle of zero area.
  ASSERT_EQ(r.mesh.normals.size(), r.mesh.num_vertices());
  std::vector<bool> used(r.mesh.num_vertices());
  std::size_t zero_area = 0;
  for (const Triangle& t : r.mesh.triangles) {
    for (std::uint32_t v : t) used[v] = true;
    const Eigen::Vector3d a = r.mesh.positions[t[0]].cast<double>();
    const double area2 = (r.mesh.positions[t[1]].cast<double>() - a)
                             .cross(r.mesh.positions[t[2]].cast<double>() - a)
                             .norm();
    zero_area += area2 < 1e-12 ? 1 : 0;  // 0.5 mm^2 / 1e6: far below a voxel's 1e-4 m^2
  }
  EXPECT_EQ(std::count(used.begin(), used.end(), false), 0) << "vertices no triangle uses";
  EXPECT_EQ(zero_area, 0u) << "zero-area triangles";
  std::size_t non_unit = 0;
  for (const Eigen::Vector3f& n : r.mesh.normals) non_unit += std::abs(n.norm() - 1) > 1e-4f;
  EXPECT_EQ(non_unit, 0u) << "normals that are not unit length";
  const TriangleMesh& person = studio_->scene().people[0].posed;
  const eval::SurfaceMetricsConfig mc{.samples = 40000, .seed = 3, .thresholds_m = {0.005, 0.01}};
  const eval::SurfaceMetrics all = eval::CompareMeshes(r.mesh, person, mc, *pool_);
  const eval::SurfaceMetrics seen = eval::CompareMeshes(r.mesh, *visible_, mc, *pool_);
  std::printf("measured %s: accuracy median %.2f mm, visible F@1cm %.3f, %zu triangles\n",
              std::string(SurfaceMethodName(e.method)).c_str(), all.accuracy_median_m * 1000,
              seen.scores[1].fscore, r.mesh.num_triangles());
  EXPECT_LT(all.accuracy_median_m, e.max_accuracy_median_m) << SurfaceMethodName(e.method);
  EXPECT_GT(seen.scores[1].fscore, e.min_fscore_1cm_visible) << SurfaceMethodName(e.method);
  // The visible part is most of the person but not all of it (the sides between the cameras).
  EXPECT_LT(visible_->Area(), 0.97 * person.Area());
  EXPECT_GT(visible_->Area(), 0.6 * person.Area());
}

TEST_F(StudioMethods, StitchingClosesTheOrganizedFrontBackGap) {
  // Seed 001's front/back gap: the sides of the person, seen by neither camera or only at grazing
  // angles, are left open between the two cameras' meshes. Zipping their borders bridges it.
  const TriangleMesh& person = studio_->scene().people[0].posed;
  const eval::SurfaceMetricsConfig mc{.samples = 40000, .seed = 3, .thresholds_m = {0.005, 0.01}};
  eval::SurfaceMetrics m[2];
  std::size_t open[2];
  for (const bool stitch : {false, true}) {
    CaptureConfig config;
    config.method = SurfaceMethod::kOrganized;
    config.stitch = stitch;
    CapturePipeline pipeline(studio_->rig(), config);
    const CaptureResult r = pipeline.Process(*set_, *pool_);
    ASSERT_TRUE(r.mesh.Validate().has_value());
    m[stitch] = eval::CompareMeshes(r.mesh, person, mc, *pool_);
    meshing::StitchScratch scratch;
    open[stitch] = meshing::CountBoundaryEdges(r.mesh, scratch);
  }
  std::printf(
      "organized whole-person F@1cm %.3f -> %.3f, completeness %.3f -> %.3f, accuracy "
      "median %.2f -> %.2f mm, open edges %zu -> %zu\n",
      m[0].scores[1].fscore, m[1].scores[1].fscore, m[0].scores[1].recall, m[1].scores[1].recall,
      m[0].accuracy_median_m * 1000, m[1].accuracy_median_m * 1000, open[0], open[1]);
  // Measured (2026-12-12): F@1cm 0.918 -> 0.972, completeness 0.849 -> 0.952, accuracy median
  // 1.30 -> 1.50 mm, open edges 3506 -> 3013 (most open edges are the masks' holes and the outline
  // of hands and head, not the gap).
  EXPECT_GT(m[1].scores[1].recall, m[0].scores[1].recall + 0.05);
  EXPECT_GT(m[1].scores[1].fscore, m[0].scores[1].fscore + 0.03);
  EXPECT_LT(m[1].accuracy_median_m, 0.002);
  EXPECT_LT(static_cast<double>(open[1]), 0.9 * static_cast<double>(open[0]));
}

INSTANTIATE_TEST_SUITE_P(
    AllMethods, StudioMethods,
    // Measured on this frame (2026-12-12): tsdf 1.3 mm / 0.91 and 1.4 mm / 0.95, occupancy
    // 7.7 mm / 0.84 (at 5 mm, blurred for the sparse points, 5.1 mm / 0.84), hoppe 1.4 mm / 0.98,
    // organized 1.3 mm / 0.97; hoppe with knn planes (centroids average the noise) 0.72 mm / 0.975
    // oriented by the tree, 0.76 mm / 0.956 towards the sensor. Hoppe's grid normals under
    // preprocess::GridNormal's rule (the depth-jump test added): 1.43 mm / 0.980 before, 1.44 mm /
    // 0.980 after (2026-12-18), held here at 1.6 mm / 0.975.
    ::testing::Values(Expect{SurfaceMethod::kTsdf, 0.01f, 0.003, 0.88},
                      Expect{SurfaceMethod::kTsdf, 0.005f, 0.003, 0.93},
                      Expect{SurfaceMethod::kOccupancy, 0.01f, 0.009, 0.8},
                      Expect{SurfaceMethod::kOccupancy, 0.005f, 0.008, 0.8},
                      Expect{SurfaceMethod::kHoppe, 0.01f, 0.0016, 0.975},
                      Expect{SurfaceMethod::kOrganized, 0.01f, 0.003, 0.94},
                      Expect{SurfaceMethod::kHoppe, 0.01f, 0.0015, 0.95, HoppeNormals::kKnnTree},
                      Expect{SurfaceMethod::kHoppe, 0.01f, 0.0015, 0.93, HoppeNormals::kKnnSensor}),
    [](const ::testing::TestParamInfo<Expect>& p) {
      const char* normals = p.param.normals == HoppeNormals::kKnnTree     ? "_knn_tree"
                            : p.param.normals == HoppeNormals::kKnnSensor ? "_knn_sensor"
                                                                          : "";
      return std::string(SurfaceMethodName(p.param.method)).append(normals) + "_" +
             std::to_string(static_cast<int>(p.param.voxel_m * 1000 + 0.5f)) + "mm";
    });

TEST(Capture, MethodNamesRoundTripAndBadNamesAreNamed) {
  for (SurfaceMethod m : {SurfaceMethod::kTsdf, SurfaceMethod::kOccupancy, SurfaceMethod::kHoppe,
                          SurfaceMethod::kOrganized}) {
    auto parsed = ParseSurfaceMethod(SurfaceMethodName(m));
    ASSERT_TRUE(parsed.has_value());
    EXPECT_EQ(*parsed, m);
  }
  auto bad = ParseSurfaceMethod("poisson");
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().message,
            "method: 'poisson' is not one of tsdf, occupancy, hoppe, organized");
}

}  // namespace
}  // namespace telemesh::pipeline
