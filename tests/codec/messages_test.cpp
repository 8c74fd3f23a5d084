// The JSON messages: round trips, and refusals that name the message, field and value.
#include "telemesh/codec/messages.hpp"

#include <string>

#include <gtest/gtest.h>

namespace telemesh::codec {
namespace {

std::vector<std::uint8_t> Text(std::string_view s) { return {s.begin(), s.end()}; }

template <typename T>
std::string ErrorOf(const Expected<T>& r) {
  return r ? std::string("(parsed)") : r.error().message;
}

TEST(Messages, HelloRoundTrip) {
  Hello h;
  h.role = Role::kPublisher;
  h.room = "studio-1.a_b";
  h.token = "s3cr3t";
  h.name = "capture pc 2";
  h.client_time_ns = 1234567890123;
  h.max_kbps = 6000;
  auto r = ParseHello(ToPayload(h));
  ASSERT_TRUE(r) << r.error().ToString();
  EXPECT_EQ(r->role, Role::kPublisher);
  EXPECT_EQ(r->room, h.room);
  EXPECT_EQ(r->token, h.token);
  EXPECT_EQ(r->name, h.name);
  EXPECT_EQ(r->client_time_ns, h.client_time_ns);
  EXPECT_EQ(r->max_kbps, 6000u);
}

TEST(Messages, StreamInfoRoundTripWithRigAndPose) {
  StreamInfo s;
  s.stream_id = 3;
  s.geometry = "meshopt";
  s.appearance = "views";
  s.tier = 1;
  s.voxel_m = 0.005f;
  Rig rig;
  SensorCalibration cam;
  cam.name = "front";
  cam.depth_camera.intrinsics = PinholeIntrinsics::FromFov(512, 424, 70.6, 60.0);
  cam.color_camera.intrinsics = PinholeIntrinsics::FromFov(1920, 1080, 84.1, 53.8);
  rig.sensors.push_back(cam);
  s.rig = rig;
  s.T_room_rig =
      Transform3d::FromAxisAngle(Eigen::Vector3d::UnitZ(), 0.5, Eigen::Vector3d(1, 2, 3));
  auto r = ParseStreamInfo(ToPayload(s));
  ASSERT_TRUE(r) << r.error().ToString();
  EXPECT_EQ(r->stream_id, 3u);
  EXPECT_EQ(r->geometry, "meshopt");
  EXPECT_EQ(r->appearance, "views");
  EXPECT_EQ(r->tier, 1u);
  EXPECT_FLOAT_EQ(r->voxel_m, 0.005f);
  ASSERT_TRUE(r->rig);
  ASSERT_EQ(r->rig->sensors.size(), 1u);
  EXPECT_EQ(r->rig->sensors[0].name, "front");
  EXPECT_NEAR(r->rig->sensors[0].color_camera.intrinsics.fx, cam.color_camera.intrinsics.fx, 1e-9);
  EXPECT_LT((r->T_room_rig.ToMatrix() - s.T_room_rig.ToMatrix()).norm(), 1e-12);
}

TEST(Messages, StatsControlWelcomeByeErrorRoundTrip) {
  Stats st;
  st.client_time_ns = 5;
  st.kbps = 5400.5;
  st.frame_ms = 21.5;
  st.tier = 2;
  st.dropped = 3;
  st.viewers = 32;
  auto s = ParseStats(ToPayload(st));
  ASSERT_TRUE(s);
  EXPECT_EQ(s->client_time_ns, 5);
  EXPECT_DOUBLE_EQ(s->kbps, 5400.5);
  EXPECT_EQ(s->viewers, 32u);
  auto c = ParseControl(ToPayload(Control{"tier", 1, 900}));
  ASSERT_TRUE(c);
  EXPECT_EQ(c->action, "tier");
  EXPECT_EQ(c->max_kbps, 900u);
  auto a = ParseControl(ToPayload(Control{"auto", 0, 0}));
  ASSERT_TRUE(a);
  EXPECT_EQ(a->action, "auto");
  auto w = ParseWelcome(ToPayload(Welcome{9, 1, 2, 3}));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->client_id, 9u);
  EXPECT_EQ(w->relay_send_ns, 3);
  auto b = ParseBye(ToPayload(Bye{"done"}));
  ASSERT_TRUE(b);
  EXPECT_EQ(b->reason, "done");
  auto e = ParseErrorMessage(ToPayload(ErrorMessage{"auth", "wrong token"}));
  ASSERT_TRUE(e);
  EXPECT_EQ(e->code, "auth");
}

TEST(Messages, RefusalsNameMessageFieldAndValue) {
  EXPECT_EQ(ErrorOf(ParseHello(Text("not json"))), "hello message: payload is not JSON");
  EXPECT_EQ(ErrorOf(ParseHello(Text("[1,2]"))), "hello message: payload is not a JSON object");
  EXPECT_EQ(ErrorOf(ParseHello(Text(R"({"room":"a"})"))), "hello message: role: missing");
  EXPECT_EQ(ErrorOf(ParseHello(Text(R"({"role":"boss","room":"a"})"))),
            "hello message: role: 'boss' is not publisher or viewer");
  EXPECT_EQ(ErrorOf(ParseHello(Text(R"({"role":"viewer","room":"../etc"})"))),
            "hello message: room: '../etc' is not 1-64 characters of A-Z a-z 0-9 _ . -");
  EXPECT_EQ(ErrorOf(ParseHello(Text(R"({"role":"viewer","room":"a","max_kbps":-1})"))),
            "hello message: max_kbps: -1 is out of range");
  EXPECT_EQ(ErrorOf(ParseHello(Text(R"({"role":"viewer","room":"a","client_time_ns":"x"})"))),
            "hello message: client_time_ns: \"x\" is not an integer");
  const std::string long_token(300, 't');
  EXPECT_EQ(
      ErrorOf(ParseHello(Text(R"({"role":"viewer","room":"a","token":")" + long_token + R"("})"))),
      "hello message: token: 300 characters, at most 256");
  EXPECT_EQ(ErrorOf(ParseStats(Text(R"({"kbps":1e300})"))),
            "stats message: kbps: 1e+300 is outside [0, 1000000000]");
  EXPECT_EQ(
      ErrorOf(ParseControl(Text(R"({"action":"reboot"})"))),
      "control message: action: 'reboot' is not tier, auto, keyframe, bitrate, pause or resume");
  EXPECT_EQ(ErrorOf(ParseStreamInfo(Text(R"({"stream_id":1,"T_room_rig":[1,2]})"))),
            "stream info message: T_room_rig: is not an array of 16 numbers");
  EXPECT_EQ(ErrorOf(ParseStreamInfo(
                        Text(R"({"stream_id":1,"T_room_rig":[2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]})")))
                .rfind("stream info message: T_room_rig: is not a rigid transform (", 0),
            0u);
  auto rig = ParseStreamInfo(Text(R"({"stream_id":1,"rig":{"sensors":[]}})"));
  ASSERT_FALSE(rig);
  EXPECT_NE(rig.error().message.find("stream info message: rig"), std::string::npos)
      << rig.error().message;
  // Invalid UTF-8 inside a string is not JSON.
  EXPECT_EQ(ErrorOf(ParseBye(Text("{\"reason\":\"\xff\xfe\"}"))),
            "bye message: payload is not JSON");
}

TEST(Messages, RoomNames) {
  EXPECT_TRUE(IsValidRoomName("demo"));
  EXPECT_TRUE(IsValidRoomName(std::string(64, 'a')));
  EXPECT_FALSE(IsValidRoomName(std::string(65, 'a')));
  EXPECT_FALSE(IsValidRoomName(""));
  EXPECT_FALSE(IsValidRoomName("a/b"));
  EXPECT_FALSE(IsValidRoomName("a b"));
}

}  // namespace
}  // namespace telemesh::codec
