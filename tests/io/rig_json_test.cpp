#include "telemesh/io/rig_json.hpp"

#include <gtest/gtest.h>

#include "support/test_data.hpp"

namespace telemesh::io {
namespace {

Rig TwoCameraRig() {
  Rig rig;
  SensorCalibration a;
  a.name = "front";
  a.depth_camera.intrinsics = {512, 424, 365.456, 365.456, 254.878, 205.395};
  a.depth_camera.distortion = {0.0905474, -0.26819, 0, 0, 0.0950862, 0, 0, 0};
  a.color_camera.intrinsics = {1920, 1080, 1081.37, 1081.37, 959.5, 539.5};
  a.T_rig_depth = Transform3d::FromAxisAngle({0, 1, 0}, 0.1, {0.0, 1.1, -2.1});
  a.T_color_depth = Transform3d::FromAxisAngle({1, 0, 0}, 0.001, {0.052, 0, 0});
  a.min_depth_m = 0.5;
  a.max_depth_m = 4.5;
  SensorCalibration b = a;
  b.name = "back";
  b.T_rig_depth = Transform3d::FromAxisAngle({0, 1, 0}, 3.14159, {0.0, 1.1, 2.1});
  b.depth_units_per_m = 5000;
  rig.sensors = {a, b};
  return rig;
}

TEST(RigJson, RoundTripIsExact) {
  const Rig rig = TwoCameraRig();
  auto back = ParseRigJson(RigToJson(rig));
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& s = rig.sensors[i];
    const auto& t = back->sensors[i];
    EXPECT_EQ(s.name, t.name);
    EXPECT_EQ(s.depth_camera.intrinsics.fx, t.depth_camera.intrinsics.fx);
    EXPECT_EQ(s.depth_camera.distortion.k3, t.depth_camera.distortion.k3);
    EXPECT_EQ(s.color_camera.intrinsics.width, t.color_camera.intrinsics.width);
    EXPECT_EQ(s.T_rig_depth.ToMatrix(), t.T_rig_depth.ToMatrix());
    EXPECT_EQ(s.T_color_depth.ToMatrix(), t.T_color_depth.ToMatrix());
    EXPECT_EQ(s.depth_units_per_m, t.depth_units_per_m);
    EXPECT_EQ(s.max_depth_m, t.max_depth_m);
  }
}

TEST(RigJson, FileRoundTrip) {
  telemesh::testing::ScratchDir dir;
  ASSERT_TRUE(WriteRigJson(dir.path() / "rig.json", TwoCameraRig()));
  auto rig = ReadRigJson(dir.path() / "rig.json");
  ASSERT_TRUE(rig) << rig.error().message;
  EXPECT_EQ(rig->sensors[1].name, "back");
}

struct BadCase {
  std::string json;
  std::string message;
};

TEST(RigJson, BadInputNamesTheFieldAndValue) {
  const std::string cam =
      R"("depth_camera": {"width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240})";
  const BadCase cases[] = {
      {"{", "rig.json: is not valid JSON"},
      {"[]", "rig.json: top level is not a JSON object"},
      {"{}", "rig.json: missing field 'sensors'"},
      {R"({"sensors": []})", "rig.json: sensors: must be a non-empty array"},
      {R"({"version": 7, "sensors": []})",
       "rig.json: version: 7 is not a supported rig format version (expected 1)"},
      {R"({"sensors": [{"depth_camera": {}}]})", "rig.json: sensors[0]: missing field 'name'"},
      {R"({"sensors": [{"name": "a", "depth_camera": {"width": 640, "height": 480, "fx": -3, "fy": 500, "cx": 320, "cy": 240}}]})",
       "rig.json: sensors[0].depth_camera: fx: -3 is not a positive focal length"},
      {R"({"sensors": [{"name": "a", "depth_camera": {"width": 1e12, "height": 480}}]})",
       "rig.json: sensors[0].depth_camera.width: 1000000000000.0 is not an image size in 1-65535"},
      {R"({"sensors": [{"name": "a", "depth_camera": {"width": 640, "height": 480, "fx": "x", "fy": 500, "cx": 320, "cy": 240}}]})",
       "rig.json: sensors[0].depth_camera.fx: \"x\" is not a number"},
      {R"({"sensors": [{"name": "a", )" + cam + R"(, "T_rig_depth": [1,2,3]}]})",
       "rig.json: sensors[0].T_rig_depth: must be 16 numbers (a row-major 4x4 matrix)"},
      {R"({"sensors": [{"name": "a", )" + cam +
           R"(, "T_rig_depth": [2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]})",
       "rig.json: sensors[0].T_rig_depth: rotation is not orthonormal (|R^T R - I| = 3 > 0.0001)"},
      {R"({"sensors": [{"name": "a", )" + cam + R"(, "depth_units_per_m": -1}]})",
       "rig.json: sensors[0].depth_units_per_m: -1 is not a positive scale"},
      {R"({"sensors": [{"name": "a", )" + cam + R"(}, {"name": "a", )" + cam + "}]}",
       "rig.json: sensors[1] (a): name is used by an earlier sensor"},
  };
  for (const BadCase& c : cases) {
    auto r = ParseRigJson(c.json);
    ASSERT_FALSE(r) << c.json;
    EXPECT_EQ(r.error().message, c.message) << c.json;
  }
}

}  // namespace
}  // namespace telemesh::io
