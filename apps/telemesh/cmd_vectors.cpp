// telemesh write-vectors [--out DIR] [--check]: binary test vectors of the wire format, the JSON
// messages, the mesh codec (every backend and appearance), the audio packet and a recording, each
// beside the C++ decoders' output (NAME.json, raw little-endian arrays), listed in manifest.json.
// The same bytes on every run: fixed inputs, no clocks, no random seeds. With --check the vectors
// in DIR are decoded again and compared with their .json and arrays instead (docs/wire-format.md).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "telemesh/codec/audio.hpp"
#include "telemesh/codec/frame.hpp"
#include "telemesh/codec/map_node.hpp"
#include "telemesh/codec/map_update.hpp"
#include "telemesh/codec/messages.hpp"
#include "telemesh/codec/wire.hpp"
#include "telemesh/core/little_endian.hpp"
#include "telemesh/io/audio_source.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/texture/view_texture.hpp"

namespace telemesh::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Bytes = std::vector<std::uint8_t>;
using codec::MessageType;

// The sender id and clocks every vector uses (a relay has rewritten the capture times).
constexpr std::uint32_t kSender = 7;
constexpr std::int64_t kT0 = 1'700'000'000'123'456'789;  // above 2^53: exact integers matter

// ------------------------------------------------------------------------------------------------
// Inputs, built deterministically.

// Rounds to a 0.1 mm grid, so that a last-bit difference of sin/cos between C libraries cannot
// change the encoded bytes.
float Grid(double v) { return static_cast<float>(std::round(v * 1e4) / 1e4); }

// A person-sized surface of revolution (legs, torso, head; rig frame: x right, y down, z forward,
// 2 m in front of camera 0), `rings` x `segments` quads plus two caps, counter-clockwise from
// outside, with vertex colours. `phase` moves the arms a little from frame to frame.
TriangleMesh MakePerson(int rings, int segments, double phase) {
  TriangleMesh m;
  const double kPi = 3.14159265358979323846;
  auto radius = [&](double s) {  // s: 0 at the feet, 1 at the top of the head
    const double legs = 0.13 + 0.05 * s;
    const double torso = 0.2 + 0.03 * std::sin(kPi * (s - 0.45) / 0.35);
    const double head = 0.11 * std::sqrt(std::max(0.0, 1.0 - std::pow((s - 0.91) / 0.09, 2)));
    if (s < 0.45) return legs;
    if (s < 0.8) return torso;
    if (s < 0.82) return 0.06;
    return std::max(head, 0.02);
  };
  for (int i = 0; i <= rings; ++i) {
    const double s = static_cast<double>(i) / rings;
    const double y = 0.85 - 1.7 * s;
    const double r = radius(s) * (1.0 + 0.05 * std::sin(phase + 6 * s));
    for (int j = 0; j < segments; ++j) {
      const double a = 2 * kPi * j / segments;
      m.positions.push_back({Grid(r * std::cos(a)), Grid(y), Grid(2.0 + r * std::sin(a))});
      const auto channel = [](double v) {
        return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
      };
      m.colors.push_back({channel(60 + 180 * s), channel(128 + 100 * std::cos(a + phase)),
                          channel(40 + 20 * (j % 4))});
    }
  }
  const auto at = [&](int i, int j) {
    return static_cast<std::uint32_t>(i * segments + (j % segments));
  };
  for (int i = 0; i < rings; ++i) {
    for (int j = 0; j < segments; ++j) {
      // Ring i is below ring i + 1 (y down): seen from outside, (i,j) (i,j+1) (i+1,j+1) turns
      // counter-clockwise with this winding.
      m.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      m.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  }
  const auto bottom = static_cast<std::uint32_t>(m.positions.size());
  m.positions.push_back({0.0f, Grid(0.86), 2.0f});
  m.colors.push_back({30, 30, 30});
  const auto top = static_cast<std::uint32_t>(m.positions.size());
  m.positions.push_back({0.0f, Grid(-0.86), 2.0f});
  m.colors.push_back({200, 170, 150});
  for (int j = 0; j < segments; ++j) {
    m.triangles.push_back({bottom, at(0, j + 1), at(0, j)});
    m.triangles.push_back({top, at(rings, j), at(rings, j + 1)});
  }
  return m;
}

// Two colour cameras, front and back, 160 x 120; the front one with a little lens distortion and
// the colour camera 5 cm beside the depth camera.
Rig MakeRig() {
  Rig rig;
  for (int k = 0; k < 2; ++k) {
    SensorCalibration s;
    s.name = fmt::format("cam{}", k);
    s.depth_camera.intrinsics = {160, 120, 120.0, 120.0, 79.5, 59.5};
    s.color_camera = s.depth_camera;
    if (k == 0) s.color_camera.distortion.k1 = 0.05;
    if (k == 1) {
      Eigen::Matrix3d R = Eigen::Vector3d(-1, 1, -1).asDiagonal();  // half a turn about y
      s.T_rig_depth = Transform3d::FromRt(R, Eigen::Vector3d(0, 0, 4.0));
    }
    s.T_color_depth = Transform3d::FromRt(Eigen::Matrix3d::Identity(), {-0.05, 0, 0});
    rig.sensors.push_back(s);
  }
  return rig;
}

// A texture pattern (the tiled colour images): integer arithmetic only.
ColorImage MakeTexture(const texture::TileLayout& layout) {
  ColorImage t(layout.width(), layout.height());
  for (int y = 0; y < t.height(); ++y) {
    for (int x = 0; x < t.width(); ++x) {
      const int tile = x / layout.tile_width;
      t(x, y) = {static_cast<std::uint8_t>((x * 3 + y) & 255),
                 static_cast<std::uint8_t>(((x / 8 + y / 8) % 2) * 120 + 60),
                 static_cast<std::uint8_t>(tile * 150 + (y & 63))};
    }
  }
  return t;
}

// Views appearance on `m`: each vertex takes the camera it faces (front or back), its UV is that
// camera's projection, and each camera's crop is the box of its vertices' texels.
std::vector<codec::TextureRegion> AddViews(TriangleMesh& m, const Rig& rig,
                                           const texture::TileLayout& layout) {
  const auto cameras = texture::UvCamerasFromRig(rig);
  m.colors.clear();
  m.source_camera.resize(m.positions.size());
  m.uvs.resize(m.positions.size());
  std::vector<std::array<int, 4>> box(cameras.size(), {1 << 30, 1 << 30, -1, -1});
  for (std::size_t v = 0; v < m.positions.size(); ++v) {
    const std::uint8_t c = m.positions[v].z() < 2.0f ? 0 : 1;
    m.source_camera[v] = c;
    m.uvs[v] = texture::ViewUv(cameras[c], c, layout, m.positions[v]);
    const int x =
        static_cast<int>(std::floor(m.uvs[v].x() * static_cast<float>(layout.width()) - 0.5f));
    const int y =
        static_cast<int>(std::floor(m.uvs[v].y() * static_cast<float>(layout.height()) - 0.5f));
    auto& b = box[c];
    b = {std::min(b[0], x - 1), std::min(b[1], y - 1), std::max(b[2], x + 3),
         std::max(b[3], y + 3)};
  }
  std::vector<codec::TextureRegion> regions;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    const int x0 = static_cast<int>(c) * layout.tile_width;
    const auto& b = box[c];
    if (b[2] < 0) continue;
    codec::TextureRegion r;
    r.camera = static_cast<std::uint8_t>(c);
    r.x = std::clamp(b[0], x0, x0 + layout.tile_width);
    r.y = std::clamp(b[1], 0, layout.tile_height);
    r.width = std::clamp(b[2], x0, x0 + layout.tile_width) - r.x;
    r.height = std::clamp(b[3], 0, layout.tile_height) - r.y;
    regions.push_back(r);
  }
  return regions;
}

// ------------------------------------------------------------------------------------------------
// Describing what the C++ decoders make of a message: the .json beside it and its arrays.

struct Description {
  json doc;
  std::map<std::string, Bytes> arrays;  // file suffix ("positions.f32") -> bytes
};

template <typename T>
Bytes Raw(const T* data, std::size_t bytes) {
  const auto* p = reinterpret_cast<const std::uint8_t*>(data);
  return Bytes(p, p + bytes);  // little-endian: the build machines are (static_assert below)
}
static_assert(std::endian::native == std::endian::little);

std::string Str(std::int64_t v) { return std::to_string(v); }
std::string Str(std::uint64_t v) { return std::to_string(v); }

json HeaderJson(const codec::MessageHeader& h) {
  return {{"type", static_cast<int>(h.type)},
          {"type_name", std::string(codec::MessageTypeName(h.type))},
          {"flags", h.flags},
          {"stream_id", h.stream_id},
          {"sender_id", h.sender_id},
          {"sequence", Str(h.sequence)},
          {"capture_time_ns", Str(h.capture_time_ns)},
          {"payload_size", h.payload_size},
          {"crc32c", h.crc32c}};
}

Expected<json> JsonFields(const codec::MessageView& m) {
  const auto p = m.payload;
  switch (m.header.type) {
    case MessageType::kHello: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseHello(p));
      return json{{"role", v.role == codec::Role::kPublisher ? "publisher" : "viewer"},
                  {"room", v.room},
                  {"token", v.token},
                  {"name", v.name},
                  {"client_time_ns", Str(v.client_time_ns)},
                  {"max_kbps", v.max_kbps}};
    }
    case MessageType::kWelcome: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseWelcome(p));
      return json{{"client_id", v.client_id},
                  {"client_time_ns", Str(v.client_time_ns)},
                  {"relay_receive_ns", Str(v.relay_receive_ns)},
                  {"relay_send_ns", Str(v.relay_send_ns)}};
    }
    case MessageType::kStreamInfo: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseStreamInfo(p));
      json pose = json::array();
      const Eigen::Matrix4d M = v.T_room_rig.ToMatrix();
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) pose.push_back(M(r, c));
      return json{{"stream_id", v.stream_id},
                  {"kind", v.kind},
                  {"geometry", v.geometry},
                  {"appearance", v.appearance},
                  {"tier", v.tier},
                  {"voxel_m", v.voxel_m},
                  {"has_rig", v.rig.has_value()},
                  {"rig_sensors", v.rig ? v.rig->size() : 0},
                  {"T_room_rig", pose},
                  {"sample_rate", v.sample_rate},
                  {"channels", v.channels},
                  {"frame_ms", v.frame_ms}};
    }
    case MessageType::kStats: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseStats(p));
      return json{{"client_time_ns", Str(v.client_time_ns)},
                  {"relay_receive_ns", Str(v.relay_receive_ns)},
                  {"relay_send_ns", Str(v.relay_send_ns)},
                  {"echo_client_time_ns", Str(v.echo_client_time_ns)},
                  {"kbps", v.kbps},
                  {"frame_ms", v.frame_ms},
                  {"tier", v.tier},
                  {"dropped", v.dropped},
                  {"queued", v.queued},
                  {"viewers", v.viewers},
                  {"wanted_tier", v.wanted_tier}};
    }
    case MessageType::kControl: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseControl(p));
      return json{{"action", v.action}, {"tier", v.tier}, {"max_kbps", v.max_kbps}};
    }
    case MessageType::kBye: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseBye(p));
      return json{{"reason", v.reason}};
    }
    case MessageType::kError: {
      TELEMESH_ASSIGN_OR_RETURN(const auto v, codec::ParseErrorMessage(p));
      return json{{"code", v.code}, {"message", v.message}};
    }
    default:
      return MakeError(ErrorCode::kInvalidArgument, "not a JSON message");
  }
}

// How to decode a mesh vector: draco allowed, and the stream info (file name) whose rig gives the
// receiver's UVs.
struct MeshDecode {
  bool allow_draco = false;
  std::string stream_info;  // empty: none
};

Expected<Description> DescribeMesh(const fs::path& dir, const codec::MessageView& m,
                                   const MeshDecode& how) {
  codec::FrameDecoder decoder;
  codec::DecodedFrame f;
  TELEMESH_RETURN_IF_ERROR(decoder.Decode(m.payload, f, {}, how.allow_draco));
  Description d;
  TriangleMesh& mesh = f.mesh;
  bool receiver_uvs = false;
  if (f.appearance == codec::Appearance::kViews && !f.uvs_sent) {
    if (how.stream_info.empty()) {
      return MakeError(ErrorCode::kInvalidArgument, "views without UVs need a stream info");
    }
    std::ifstream in(dir / how.stream_info, std::ios::binary);
    const Bytes bytes((std::istreambuf_iterator<char>(in)), {});
    TELEMESH_ASSIGN_OR_RETURN(const auto info_msg, codec::ParseMessage(bytes, {}));
    TELEMESH_ASSIGN_OR_RETURN(const auto info, codec::ParseStreamInfo(info_msg.payload));
    if (!info.rig) return MakeError(ErrorCode::kInvalidArgument, "the stream info has no rig");
    TELEMESH_RETURN_IF_ERROR(
        texture::ComputeReceiverUvs(mesh, texture::UvCamerasFromRig(*info.rig)));
    receiver_uvs = true;
  }
  mesh.ComputeVertexNormals();
  const std::size_t nv = mesh.num_vertices();
  d.arrays["positions.f32"] = Raw(mesh.positions.data(), nv * 12);
  d.arrays["normals.f32"] = Raw(mesh.normals.data(), nv * 12);
  d.arrays["indices.u32"] = Raw(mesh.triangles.data(), mesh.num_triangles() * 12);
  if (!mesh.colors.empty()) d.arrays["colors.u8"] = Raw(mesh.colors.data(), nv * 3);
  if (!mesh.source_camera.empty())
    d.arrays["source_camera.u8"] = Raw(mesh.source_camera.data(), nv);
  if (!mesh.uvs.empty()) d.arrays["uvs.f32"] = Raw(mesh.uvs.data(), nv * 8);
  // The geometry header, read as the decoder did.
  const auto geometry = m.payload.subspan(codec::kFrameHeaderSize, f.sizes.geometry);
  TELEMESH_ASSIGN_OR_RETURN(const auto gi, codec::ParseGeometryHeader(geometry));
  json frame = {{"appearance", std::string(codec::AppearanceName(f.appearance))},
                {"backend", std::string(codec::GeometryBackendName(f.backend))},
                {"uvs_sent", f.uvs_sent},
                {"receiver_uvs", receiver_uvs},
                {"geometry_bytes", f.sizes.geometry},
                {"appearance_bytes", f.sizes.appearance},
                {"num_vertices", nv},
                {"num_triangles", mesh.num_triangles()},
                {"position_bits", gi.position_bits},
                {"color_bits", gi.color_bits},
                {"uv_bits", gi.uv_bits},
                {"origin", {gi.origin.x(), gi.origin.y(), gi.origin.z()}},
                {"extent", {gi.extent.x(), gi.extent.y(), gi.extent.z()}}};
  if (f.appearance == codec::Appearance::kViews) {
    json regions = json::array();
    // The JPEGs lie back to back after the region table (docs/codec.md).
    std::size_t at = codec::kFrameHeaderSize + f.sizes.geometry + 8 + 16 * f.regions.size();
    for (std::size_t i = 0; i < f.regions.size(); ++i) {
      const auto& r = f.regions[i];
      const std::uint32_t size =
          Load32(m.payload.data() + codec::kFrameHeaderSize + f.sizes.geometry + 8 + 16 * i + 12);
      const auto jpeg = m.payload.subspan(at, size);
      d.arrays[fmt::format("region{}.jpg", i)] = Bytes(jpeg.begin(), jpeg.end());
      regions.push_back({{"camera", r.camera},
                         {"x", r.x},
                         {"y", r.y},
                         {"width", r.width},
                         {"height", r.height},
                         {"jpeg_size", size},
                         {"jpeg_crc32c", codec::Crc32c(jpeg)}});
      at += size;
    }
    // The decoded texture, by its checksum (a browser decodes the JPEGs itself).
    const auto pixels =
        std::span(reinterpret_cast<const std::uint8_t*>(f.texture.data()), f.texture.size() * 3);
    frame["texture"] = {{"width", f.texture.width()},
                        {"height", f.texture.height()},
                        {"pixels_crc32c", codec::Crc32c(pixels)},
                        {"regions", regions}};
  }
  d.doc["frame"] = frame;
  return d;
}

Expected<Description> DescribeAudio(const codec::MessageView& m) {
  TELEMESH_ASSIGN_OR_RETURN(const auto a, codec::ParseAudioPayload(m.payload));
  Description d;
  d.doc["audio"] = {{"sample_rate", a.sample_rate},
                    {"channels", a.channels},
                    {"samples_per_channel", a.samples_per_channel},
                    {"pre_skip", a.pre_skip},
                    {"opus_bytes", a.opus.size()},
                    {"opus_crc32c", codec::Crc32c(a.opus)}};
  return d;
}

Expected<Description> DescribeRecording(std::span<const std::uint8_t> bytes) {
  codec::StreamParser parser;
  parser.Feed(bytes);
  json messages = json::array();
  std::size_t offset = 0;
  for (;;) {
    TELEMESH_ASSIGN_OR_RETURN(const auto r, parser.Next());
    if (!r.ready) break;
    const std::size_t size = codec::MessageSize(r.message.header.payload_size);
    messages.push_back(
        {{"offset", offset}, {"size", size}, {"header", HeaderJson(r.message.header)}});
    offset += size;
  }
  if (parser.buffered() != 0) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("recording: {} bytes after the last message", parser.buffered()));
  }
  Description d;
  d.doc["messages"] = messages;
  return d;
}

std::string_view BlockOpName(codec::BlockOp op) {
  return op == codec::BlockOp::kAdded     ? "added"
         : op == codec::BlockOp::kChanged ? "changed"
                                          : "removed";
}

Expected<Description> DescribeMapUpdate(const codec::MessageView& m) {
  codec::MapUpdateDecoder decoder;
  codec::DecodedMapUpdate u;
  TELEMESH_RETURN_IF_ERROR(decoder.Decode(m.payload, u));
  TELEMESH_ASSIGN_OR_RETURN(const auto view, codec::ParseMapUpdate(m.payload));
  Description d;
  json blocks = json::array();
  for (std::size_t i = 0; i < u.blocks.size(); ++i) {
    auto& b = u.blocks[i];
    json e = {{"key", {b.key.x, b.key.y, b.key.z}},
              {"op", std::string(BlockOpName(b.op))},
              {"version", Str(b.version)},
              {"geometry_bytes", view.entries[i].geometry.size()},
              {"num_vertices", b.mesh.num_vertices()},
              {"num_triangles", b.mesh.num_triangles()}};
    if (b.op != codec::BlockOp::kRemoved) {
      b.mesh.ComputeVertexNormals();
      const std::size_t nv = b.mesh.num_vertices();
      const std::string k = fmt::format("block{}_", i);
      d.arrays[k + "positions.f32"] = Raw(b.mesh.positions.data(), nv * 12);
      d.arrays[k + "normals.f32"] = Raw(b.mesh.normals.data(), nv * 12);
      d.arrays[k + "indices.u32"] = Raw(b.mesh.triangles.data(), b.mesh.num_triangles() * 12);
      if (!b.mesh.colors.empty()) d.arrays[k + "colors.u8"] = Raw(b.mesh.colors.data(), nv * 3);
    }
    blocks.push_back(e);
  }
  d.doc["map_update"] = {{"voxel_m", u.info.voxel_m},
                         {"block_voxels", u.info.block_voxels},
                         {"store_version", Str(u.info.store_version)},
                         {"blocks", blocks}};
  return d;
}

Expected<Description> DescribeScanState(const codec::MessageView& m) {
  codec::ScanState s;
  TELEMESH_RETURN_IF_ERROR(codec::ParseScanState(m.payload, s));
  Description d;
  static constexpr const char* kTracking[] = {"ok", "lost", "relocalised"};
  json pose = json::array();
  for (float v : s.T_world_cam) pose.push_back(v);
  d.doc["scan_state"] = {{"frame_index", Str(s.frame_index)},
                         {"tracking", kTracking[static_cast<int>(s.tracking)]},
                         {"paused", s.paused},
                         {"fused", s.fused},
                         {"T_world_cam", pose},
                         {"fx", s.fx},
                         {"fy", s.fy},
                         {"cx", s.cx},
                         {"cy", s.cy},
                         {"width", s.width},
                         {"height", s.height},
                         {"frames_fused", s.frames_fused},
                         {"frames_lost", s.frames_lost},
                         {"trajectory_points", s.trajectory.size() / 3},
                         {"jpeg_bytes", s.jpeg.size()},
                         {"jpeg_crc32c", codec::Crc32c(s.jpeg)}};
  d.arrays["trajectory.f32"] = Raw(s.trajectory.data(), s.trajectory.size() * 4);
  return d;
}

Expected<Description> DescribeMapNode(const codec::MessageView& m) {
  codec::MapNode n;
  TELEMESH_RETURN_IF_ERROR(codec::DecodeMapNode(m.payload, n));
  Description d;
  json parts = json::array();
  for (std::size_t at = codec::kMapNodeHeaderSize;
       at + codec::kMapNodePartHeaderSize <= m.payload.size();) {
    const std::uint8_t* p = m.payload.data() + at;
    parts.push_back({{"kind", p[0]},
                     {"compression", p[1]},
                     {"raw_size", Load32(p + 4)},
                     {"stored_size", Load32(p + 8)}});
    at += codec::kMapNodePartHeaderSize + Load32(p + 8);
  }
  d.doc["map_node"] = {{"ix", n.ix},
                       {"iy", n.iy},
                       {"size_m", n.size_m},
                       {"node_version", Str(n.node_version)},
                       {"origin_z", n.origin_z},
                       {"removed", n.removed},
                       {"parts", parts},
                       {"points", n.point_xyz.size() / 3},
                       {"vertices", n.vertices.size() / 5},
                       {"triangles", n.indices.size() / 3},
                       {"texture_bytes", n.texture_jpeg.size()},
                       {"texture_crc32c", codec::Crc32c(n.texture_jpeg)}};
  d.arrays["points_xyz.f32"] = Raw(n.point_xyz.data(), n.point_xyz.size() * 4);
  d.arrays["points_rgb.u8"] = Raw(n.point_rgb.data(), n.point_rgb.size());
  d.arrays["vertices.f32"] = Raw(n.vertices.data(), n.vertices.size() * 4);
  d.arrays["indices.u32"] = Raw(n.indices.data(), n.indices.size() * 4);
  d.arrays["texture.jpg"] = n.texture_jpeg;
  return d;
}

Expected<Description> DescribeFleetRobots(const codec::MessageView& m) {
  std::vector<codec::FleetRobotState> robots;
  TELEMESH_RETURN_IF_ERROR(codec::ParseFleetRobots(m.payload, robots));
  Description d;
  json list = json::array();
  for (const auto& r : robots) {
    list.push_back({{"robot", r.robot},
                    {"t_s", r.t_s},
                    {"x", r.x},
                    {"y", r.y},
                    {"z", r.z},
                    {"yaw_rad", r.yaw_rad}});
  }
  d.doc["fleet_robots"] = {{"robots", list}};
  return d;
}

// Everything the C++ makes of vector `bytes` of `kind`; an error for a corrupt vector is its
// description ({"error": ...}).
Description Describe(const fs::path& dir, const std::string& kind,
                     std::span<const std::uint8_t> bytes, const MeshDecode& how) {
  Description d;
  Expected<Description> r = Description{};
  if (kind == "recording") {
    r = DescribeRecording(bytes);
  } else {
    auto m = codec::ParseMessage(bytes, {});
    if (!m) {
      r = Unexpected(m.error());
    } else if (kind == "json") {
      auto fields = JsonFields(*m);
      if (fields) {
        r->doc["fields"] = *fields;
        r->doc["payload_text"] = std::string(m->payload.begin(), m->payload.end());
      } else {
        r = Unexpected(fields.error());
      }
    } else if (kind == "mesh_frame") {
      r = DescribeMesh(dir, *m, how);
    } else if (kind == "audio") {
      r = DescribeAudio(*m);
    } else if (kind == "map_update") {
      r = DescribeMapUpdate(*m);
    } else if (kind == "scan_state") {
      r = DescribeScanState(*m);
    } else if (kind == "map_node") {
      r = DescribeMapNode(*m);
    } else if (kind == "fleet_robots") {
      r = DescribeFleetRobots(*m);
    }
    if (r && m) r->doc["header"] = HeaderJson(m->header);
  }
  if (!r) {
    d.doc["error"] = r.error().message;
    return d;
  }
  return std::move(*r);
}

// ------------------------------------------------------------------------------------------------
// Writing and checking.

struct Vector {
  Vector(std::string name_, std::string kind_, Bytes bytes_, MeshDecode how_, std::string expect_,
         std::string note_)
      : name(std::move(name_)),
        kind(std::move(kind_)),
        bytes(std::move(bytes_)),
        how(std::move(how_)),
        expect(std::move(expect_)),
        note(std::move(note_)) {}
  std::string name;
  std::string kind;  // json, mesh_frame, audio, recording, map_update, scan_state, map_node,
                     // fleet_robots
  Bytes bytes;
  MeshDecode how;
  std::string expect;  // corrupt vectors: a substring of the C++ error
  std::string note;
};

std::string Extension(const std::string& kind) { return kind == "recording" ? ".tmrec" : ".tmmsg"; }

Status WriteFile(const fs::path& path, std::span<const std::uint8_t> bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  if (!out) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot write", path.string()));
  return {};
}
Expected<Bytes> ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return MakeError(ErrorCode::kIo, fmt::format("{}: cannot read", path.string()));
  return Bytes((std::istreambuf_iterator<char>(in)), {});
}

Bytes Message(MessageType type, std::span<const std::uint8_t> payload, std::uint32_t stream,
              std::uint64_t sequence, std::int64_t t, std::uint16_t flags = 0,
              std::uint32_t sender = kSender) {
  codec::MessageHeader h{.type = type,
                         .flags = flags,
                         .stream_id = stream,
                         .sender_id = sender,
                         .sequence = sequence,
                         .capture_time_ns = t};
  Bytes out;
  codec::AppendMessage(h, payload, out);
  return out;
}

Expected<Bytes> MeshMessage(const TriangleMesh& mesh, const codec::FrameConfig& config,
                            ImageView<const Rgb8> texture,
                            std::span<const codec::TextureRegion> regions, std::uint32_t stream,
                            std::uint64_t sequence) {
  codec::FrameEncoder encoder;
  Bytes payload;
  TELEMESH_RETURN_IF_ERROR(encoder.Encode(mesh, texture, regions, config, payload));
  return Message(MessageType::kMeshFrame, payload, stream, sequence,
                 kT0 + static_cast<std::int64_t>(sequence) * 33'333'333, codec::kFlagKeyframe);
}

Expected<std::vector<Vector>> MakeVectors() {
  std::vector<Vector> v;
  const Rig rig = MakeRig();
  std::vector<PinholeIntrinsics> sizes;
  for (const auto& s : rig.sensors) sizes.push_back(s.color_camera.intrinsics);
  const texture::TileLayout layout = texture::MakeTileLayout(sizes);

  // JSON messages.
  auto json_vector = [&](std::string name, MessageType type, const auto& m, std::uint32_t sender,
                         std::uint32_t stream = 0) {
    codec::MessageHeader h{.type = type, .stream_id = stream, .sender_id = sender};
    v.emplace_back(std::move(name), "json", codec::MakeJsonMessage(type, m, h), MeshDecode(), "",
                   "");
  };
  json_vector("hello", MessageType::kHello,
              codec::Hello{codec::Role::kViewer, "studio-1", "secret", "viewer \"w\" ü", kT0, 2500},
              0);
  json_vector("welcome", MessageType::kWelcome,
              codec::Welcome{kSender, kT0, kT0 + 1'250'000, kT0 + 1'300'000}, 0);
  codec::StreamInfo mesh_info;
  mesh_info.stream_id = 3;
  mesh_info.geometry = "meshopt";
  mesh_info.appearance = "views";
  mesh_info.voxel_m = 0.01f;
  mesh_info.rig = rig;
  mesh_info.T_room_rig = Transform3d::FromRt(
      Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()).toRotationMatrix(), {1.5, 0, -0.25});
  json_vector("stream_info_rig", MessageType::kStreamInfo, mesh_info, kSender, 3);
  codec::StreamInfo audio_info;
  audio_info.stream_id = 9;
  audio_info.kind = "audio";
  audio_info.sample_rate = 48000;
  audio_info.channels = 1;
  audio_info.frame_ms = 20;
  json_vector("stream_info_audio", MessageType::kStreamInfo, audio_info, kSender, 9);
  codec::StreamInfo vertex_info;
  vertex_info.stream_id = 1;
  vertex_info.geometry = "meshopt";
  vertex_info.appearance = "vertex";
  vertex_info.voxel_m = 0.01f;
  json_vector("stream_info_vertex", MessageType::kStreamInfo, vertex_info, kSender, 1);
  codec::Stats stats{kT0 + 5, kT0 + 10, kT0 + 20, kT0 - 40, 812.5, 33.25, 1, 2, 3, 4, 0};
  json_vector("stats", MessageType::kStats, stats, 0);
  codec::Stats offer;
  offer.queued = 0xC0FFEE;
  offer.tier = 40123;
  json_vector("stats_udp_offer", MessageType::kStats, offer, 0);
  json_vector("control", MessageType::kControl, codec::Control{"tier", 2, 0}, kSender);
  json_vector("bye", MessageType::kBye, codec::Bye{"viewer closed"}, kSender);
  json_vector("error", MessageType::kError, codec::ErrorMessage{"auth", "wrong token"}, 0);

  // Mesh frames.
  const TriangleMesh person = MakePerson(24, 32, 0.0);
  const ColorImage none;
  codec::FrameConfig vertex;
  vertex.appearance = codec::Appearance::kVertex;
  TELEMESH_ASSIGN_OR_RETURN(auto meshopt, MeshMessage(person, vertex, none.view(), {}, 1, 100));
  v.emplace_back("mesh_meshopt_vertex", "mesh_frame", meshopt, MeshDecode(), "",
                 "meshopt, vertex colours");

  TriangleMesh viewed = person;
  const auto regions = AddViews(viewed, rig, layout);
  const ColorImage texture = MakeTexture(layout);
  codec::FrameConfig views;
  views.appearance = codec::Appearance::kViews;
  views.send_uvs = true;
  TELEMESH_ASSIGN_OR_RETURN(auto sent, MeshMessage(viewed, views, texture.view(), regions, 2, 200));
  v.emplace_back("mesh_meshopt_views_uvs", "mesh_frame", sent, MeshDecode(), "",
                 "meshopt, views, UVs sent");
  views.send_uvs = false;
  TELEMESH_ASSIGN_OR_RETURN(auto receiver,
                            MeshMessage(viewed, views, texture.view(), regions, 3, 300));
  v.emplace_back("mesh_meshopt_views_receiver_uvs", "mesh_frame", receiver,
                 MeshDecode{false, "stream_info_rig.tmmsg"}, "",
                 "meshopt, views without UVs: the receiver computes them from the rig");

  auto backend = [&](std::string name, codec::GeometryBackend b, bool allow) -> Status {
    codec::FrameConfig c = vertex;
    c.geometry.backend = b;
    TELEMESH_ASSIGN_OR_RETURN(auto m, MeshMessage(person, c, none.view(), {}, 1, 101));
    v.emplace_back(std::move(name), "mesh_frame", m, MeshDecode{allow, ""}, "",
                   std::string(codec::GeometryBackendName(b)) + ", vertex colours");
    return {};
  };
  if (codec::GeometryBackendAvailable(codec::GeometryBackend::kDraco)) {
    TELEMESH_RETURN_IF_ERROR(backend("mesh_draco", codec::GeometryBackend::kDraco, true));
  }
  TELEMESH_RETURN_IF_ERROR(backend("mesh_raw_lzf", codec::GeometryBackend::kRawLzf, false));
  TELEMESH_RETURN_IF_ERROR(backend("mesh_raw_zlib", codec::GeometryBackend::kRawZlib, false));
  {
    codec::FrameConfig c = vertex;
    c.geometry.zstd_level = 3;
    TELEMESH_ASSIGN_OR_RETURN(auto m, MeshMessage(person, c, none.view(), {}, 1, 102));
    v.emplace_back("mesh_meshopt_zstd", "mesh_frame", m, MeshDecode(), "",
                   "meshopt with a zstd body (a viewer without zstd refuses it)");
  }

  // Audio: Opus packets of a 440 Hz tone.
  TELEMESH_ASSIGN_OR_RETURN(auto source, io::OpenAudioSource("tone:440", {.t_start_ns = kT0}));
  TELEMESH_ASSIGN_OR_RETURN(auto encoder, codec::AudioEncoder::Create({}));
  std::vector<Bytes> audio;
  io::AudioFrame frame;
  Bytes opus(codec::kMaxAudioPayloadBytes);
  for (int k = 0; k < 3; ++k) {
    TELEMESH_ASSIGN_OR_RETURN(const bool more, source->Next(frame));
    if (!more) return MakeError(ErrorCode::kInternal, "the tone source ended");
    TELEMESH_ASSIGN_OR_RETURN(const std::size_t n, encoder.Encode(frame.samples, opus));
    audio.push_back(Message(MessageType::kAudio, std::span(opus.data(), n), 9,
                            static_cast<std::uint64_t>(k), frame.t_capture_ns));
  }
  v.emplace_back("audio_opus", "audio", audio[2], MeshDecode(), "", "Opus, 48 kHz mono, 20 ms");

  // A recording: stream info, three frames, two audio packets.
  {
    Bytes rec = v[4].bytes;  // stream_info_vertex
    for (int k = 0; k < 3; ++k) {
      TELEMESH_ASSIGN_OR_RETURN(auto m, MeshMessage(MakePerson(8, 12, 0.3 * k), vertex, none.view(),
                                                    {}, 1, static_cast<std::uint64_t>(k)));
      rec.insert(rec.end(), m.begin(), m.end());
      if (k < 2)
        rec.insert(rec.end(), audio[static_cast<std::size_t>(k)].begin(),
                   audio[static_cast<std::size_t>(k)].end());
    }
    v.emplace_back("recording", "recording", rec, MeshDecode(), "",
                   "stream info, 3 mesh frames, 2 audio");
  }

  // Map updates: three block patches (grids on a wave, colours by formula) in 16 cm blocks.
  {
    auto patch = [](int bx, int by, int bz, int n, int phase) {
      TriangleMesh m;
      for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
          const double u = static_cast<double>(i) / (n - 1), w = static_cast<double>(j) / (n - 1);
          m.positions.push_back({Grid(0.16 * (bx + u)), Grid(0.16 * (by + w)),
                                 Grid(0.16 * bz + 0.08 + 0.03 * std::sin(6 * u + phase))});
          m.colors.push_back({static_cast<std::uint8_t>(i * 255 / (n - 1)),
                              static_cast<std::uint8_t>(j * 255 / (n - 1)),
                              static_cast<std::uint8_t>((i * 7 + j * 3 + phase * 40) & 255)});
        }
      }
      for (int j = 0; j + 1 < n; ++j) {
        for (int i = 0; i + 1 < n; ++i) {
          const auto at = [n](int x, int y) { return static_cast<std::uint32_t>(y * n + x); };
          m.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
          m.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
        }
      }
      return m;
    };
    codec::GeometryConfig g;
    g.position_bits = 12;
    auto encode = [&](const TriangleMesh& m) -> Expected<Bytes> {
      codec::GeometryEncoder enc;
      Bytes out(codec::GeometryEncodeBound(m.num_vertices(), m.num_triangles(), g));
      TELEMESH_ASSIGN_OR_RETURN(const std::size_t n, enc.Encode(m, g, out));
      out.resize(n);
      return out;
    };
    TELEMESH_ASSIGN_OR_RETURN(const Bytes g0, encode(patch(0, 0, 0, 5, 0)));
    TELEMESH_ASSIGN_OR_RETURN(const Bytes g1, encode(patch(-2, 1, 3, 7, 1)));
    TELEMESH_ASSIGN_OR_RETURN(const Bytes g2, encode(patch(4, -3, -1, 4, 2)));
    Bytes payload;
    const std::vector<codec::MapBlockEntry> delta = {
        {{0, 0, 0}, codec::BlockOp::kAdded, 12, g0},
        {{-2, 1, 3}, codec::BlockOp::kChanged, 12, g1},
        {{7, 7, -7}, codec::BlockOp::kRemoved, 12, {}}};
    TELEMESH_RETURN_IF_ERROR(codec::WriteMapUpdate({0.02f, 8, 12}, delta, payload));
    v.emplace_back("map_update_delta", "map_update",
                   Message(MessageType::kMapUpdate, payload, 1, 40, kT0 + 40), MeshDecode(), "",
                   "map update: one block added, one changed, one removed");
    const std::vector<codec::MapBlockEntry> snapshot = {
        {{-2, 1, 3}, codec::BlockOp::kAdded, 12, g1},
        {{0, 0, 0}, codec::BlockOp::kAdded, 12, g0},
        {{4, -3, -1}, codec::BlockOp::kAdded, 5, g2}};
    TELEMESH_RETURN_IF_ERROR(codec::WriteMapUpdate({0.02f, 8, 12}, snapshot, payload));
    const Bytes snap = Message(MessageType::kMapUpdate, payload, 1, 41, kT0 + 41,
                               codec::kFlagSnapshot | codec::kFlagKeyframe);
    v.emplace_back("map_update_snapshot", "map_update", snap, MeshDecode(), "",
                   "map update: the start of a snapshot (flags snapshot + keyframe), three blocks");
    // The second block given the first one's key (checksum valid).
    Bytes dup = snap;
    const std::size_t second =
        codec::kHeaderSize + codec::kMapUpdateHeaderSize + codec::kMapBlockHeaderSize + g1.size();
    Store32(dup.data() + second, static_cast<std::uint32_t>(-2));
    Store32(dup.data() + second + 4, 1);
    Store32(dup.data() + second + 8, 3);
    Store32(dup.data() + 36, codec::Crc32c(std::span(dup).subspan(codec::kHeaderSize),
                                           codec::Crc32c(std::span(dup).first(36))));
    v.emplace_back("corrupt_map_update_duplicate", "map_update", dup, MeshDecode(),
                   "is listed twice", "a block key listed twice in one update");

    codec::ScanState state;
    state.frame_index = 1234;
    state.tracking = codec::TrackingState::kRelocalised;
    state.fused = true;
    const float pose[16] = {0, -1, 0, 1.25f, 1, 0, 0, -0.5f, 0, 0, 1, 1.5f, 0, 0, 0, 1};
    std::copy(pose, pose + 16, state.T_world_cam);
    state.fx = 525.0f;
    state.fy = 525.0f;
    state.cx = 319.5f;
    state.cy = 239.5f;
    state.width = 640;
    state.height = 480;
    state.frames_fused = 1200;
    state.frames_lost = 35;
    for (int i = 0; i < 5; ++i) {
      state.trajectory.insert(state.trajectory.end(), {0.25f * static_cast<float>(i), 1.5f,
                                                       -0.125f * static_cast<float>(i)});
    }
    const std::vector<PinholeIntrinsics> one = {{32, 24, 30, 30, 15.5, 11.5}};
    const ColorImage picture = MakeTexture(texture::MakeTileLayout(one));
    TELEMESH_ASSIGN_OR_RETURN(state.jpeg, io::EncodeJpeg(picture.view(), 80));
    TELEMESH_RETURN_IF_ERROR(codec::WriteScanState(state, payload));
    v.emplace_back("scan_state", "scan_state",
                   Message(MessageType::kMapUpdate, payload, 2, 7, kT0 + 42), MeshDecode(), "",
                   "scan state: pose, intrinsics, a 5-point trajectory and a 32x24 JPEG");

    // A fleet map node: a 4 x 3 vertex height field over the node with a 32 x 32 texture, and 20
    // coloured points.
    codec::MapNode node;
    node.ix = -3;
    node.iy = 12;
    node.size_m = 12.7f;
    node.node_version = 17;
    node.origin_z = 519.25;
    for (int j = 0; j < 3; ++j) {
      for (int i = 0; i < 4; ++i) {
        const float x = 12.7f * static_cast<float>(i) / 3, y = 12.7f * static_cast<float>(j) / 2;
        node.vertices.insert(node.vertices.end(), {Grid(x), Grid(y), Grid(0.125 * i - 0.25 * j),
                                                   Grid(x / 12.7), Grid(1.0 - y / 12.7)});
      }
    }
    for (std::uint32_t j = 0; j < 2; ++j) {
      for (std::uint32_t i = 0; i < 3; ++i) {
        const std::uint32_t a = j * 4 + i;
        node.indices.insert(node.indices.end(), {a, a + 1, a + 5, a, a + 5, a + 4});
      }
    }
    for (int i = 0; i < 20; ++i) {
      node.point_xyz.insert(node.point_xyz.end(),
                            {Grid(0.6 * i + 0.3), Grid(12.0 - 0.5 * i), Grid(1.0 + 0.1 * (i % 7))});
      node.point_rgb.insert(node.point_rgb.end(), {static_cast<std::uint8_t>(12 * i), 90,
                                                   static_cast<std::uint8_t>(250 - 10 * i)});
    }
    const std::vector<PinholeIntrinsics> square = {{32, 32, 30, 30, 15.5, 15.5}};
    const ColorImage ground = MakeTexture(texture::MakeTileLayout(square));
    TELEMESH_ASSIGN_OR_RETURN(node.texture_jpeg, io::EncodeJpeg(ground.view(), 80));
    Bytes node_payload;
    TELEMESH_RETURN_IF_ERROR(codec::WriteMapNode(node, node_payload));
    v.emplace_back("map_node", "map_node",
                   Message(MessageType::kMapUpdate, node_payload, 3, 9, kT0 + 43), MeshDecode(), "",
                   "fleet map node: 20 points, a 32x32 texture, 12 vertices, 12 triangles, zlib");
    const codec::FleetRobotState robots[] = {{0, 12.5, 10.25, -4.5, 519.75, 0.5},
                                             {2, 12.5, -30.125, 8.0, 521.0, -2.75}};
    TELEMESH_RETURN_IF_ERROR(codec::WriteFleetRobots(robots, node_payload));
    v.emplace_back("fleet_robots", "fleet_robots",
                   Message(MessageType::kMapUpdate, node_payload, 3, 10, kT0 + 44), MeshDecode(),
                   "", "fleet robots' state: two robots");
  }

  // Corrupt cases.
  {
    Bytes b = v[0].bytes;
    b[b.size() - 2] ^= 0x01;
    v.emplace_back("corrupt_bad_crc", "json", b, MeshDecode(),
                   "crc32c:", "one payload bit flipped");
  }
  {
    Bytes b = meshopt;
    b.pop_back();
    v.emplace_back("corrupt_truncated", "mesh_frame", b, MeshDecode(),
                   "payload_size:", "the last payload byte cut off");
  }
  {
    Bytes b = v[0].bytes;
    b[0] = 'X';
    v.emplace_back("corrupt_bad_magic", "json", b, MeshDecode(),
                   "magic:", "the wire magic changed");
  }
  {
    // raw+lzf stored as it is (compressed size = raw_size), one index = num_vertices.
    const std::uint32_t nv = 3, nt = 1;
    Bytes geometry(codec::kGeometryHeaderSize + 4);
    geometry[0] = static_cast<std::uint8_t>(codec::GeometryBackend::kRawLzf);
    geometry[1] = 1;
    geometry[4] = 8;
    Store32(geometry.data() + 8, nv);
    Store32(geometry.data() + 12, nt);
    const float extent = 1.0f;
    std::memcpy(geometry.data() + 28, &extent, 4);
    std::memcpy(geometry.data() + 32, &extent, 4);
    const std::uint32_t raw = nv * 12 + nt * 12;
    Store32(geometry.data() + 40, raw);
    const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const std::uint32_t tri[3] = {0, 1, nv};
    const auto* px = reinterpret_cast<const std::uint8_t*>(xyz);
    const auto* pt = reinterpret_cast<const std::uint8_t*>(tri);
    geometry.insert(geometry.end(), px, px + sizeof(xyz));
    geometry.insert(geometry.end(), pt, pt + sizeof(tri));
    Bytes payload(codec::kFrameHeaderSize);
    Store32(payload.data(), codec::kFrameMagic);
    payload[4] = codec::kFrameVersion;
    payload[5] = static_cast<std::uint8_t>(codec::Appearance::kNone);
    payload[6] = 1;
    Store32(payload.data() + 8, static_cast<std::uint32_t>(geometry.size()));
    payload.insert(payload.end(), geometry.begin(), geometry.end());
    v.emplace_back("corrupt_index_out_of_range", "mesh_frame",
                   Message(MessageType::kMeshFrame, payload, 1, 5, kT0, codec::kFlagKeyframe),
                   MeshDecode(), "index 3 is not below num_vertices 3",
                   "a triangle refers to vertex 3 of 3");
  }
  {
    Bytes b = meshopt;
    b[codec::kHeaderSize] ^= 0xFF;  // the frame magic
    const std::uint32_t crc = codec::Crc32c(std::span(b).subspan(codec::kHeaderSize),
                                            codec::Crc32c(std::span(b).first(36)));
    Store32(b.data() + 36, crc);
    v.emplace_back("corrupt_frame_magic", "mesh_frame", b, MeshDecode(), "frame header: magic",
                   "the frame magic changed (checksum valid)");
  }
  return v;
}

int RunWriteVectors(const std::string& out, bool check) {
  const fs::path dir(out);
  auto vectors = MakeVectors();
  if (!vectors) return Fail(vectors.error().WithContext("write-vectors"));
  if (check) {
    // Decode what is in DIR (not what was just made) and compare with its .json and arrays.
    auto manifest_bytes = ReadFile(dir / "manifest.json");
    if (!manifest_bytes) return Fail(manifest_bytes.error());
    const json manifest =
        json::parse(manifest_bytes->begin(), manifest_bytes->end(), nullptr, false);
    if (manifest.is_discarded() || !manifest.contains("vectors")) {
      return Fail(
          Error{ErrorCode::kCorrupt, (dir / "manifest.json").string() + ": not a manifest"});
    }
    int bad = 0, checked = 0;
    for (const json& e : manifest["vectors"]) {
      const std::string name = e.value("name", "");
      const std::string kind = e.value("kind", "");
      auto bytes = ReadFile(dir / e.value("file", ""));
      auto stored_text = ReadFile(dir / (name + ".json"));
      if (!bytes || !stored_text) {
        spdlog::error("{}: missing files", name);
        ++bad;
        continue;
      }
      const json stored = json::parse(stored_text->begin(), stored_text->end(), nullptr, false);
      MeshDecode how{stored.value("allow_draco", false), stored.value("stream_info", "")};
      Description d = Describe(dir, kind, *bytes, how);
      bool ok = true;
      for (const auto& [key, value] : d.doc.items()) {
        if (!stored.contains(key) || stored[key] != value) {
          spdlog::error("{}: \"{}\" decodes to {} but {}.json says {}", name, key, value.dump(),
                        name, stored.contains(key) ? stored[key].dump() : "nothing");
          ok = false;
        }
      }
      if (stored.contains("expect") &&
          d.doc.value("error", "").find(stored["expect"].get<std::string>()) == std::string::npos) {
        spdlog::error("{}: error \"{}\" lacks \"{}\"", name, d.doc.value("error", ""),
                      stored["expect"].get<std::string>());
        ok = false;
      }
      for (const auto& [suffix, data] : d.arrays) {
        auto file = ReadFile(dir / (name + "." + suffix));
        if (!file || *file != data) {
          spdlog::error("{}: {}.{} differs from the decoder's output", name, name, suffix);
          ok = false;
        }
      }
      bad += ok ? 0 : 1;
      ++checked;
    }
    if (bad > 0 || checked == 0) {
      return Fail(Error{ErrorCode::kCorrupt,
                        fmt::format("write-vectors --check: {} of {} vectors in {} do not decode "
                                    "to their .json",
                                    bad, checked, out)});
    }
    spdlog::info("write-vectors: {} vectors in {} decode to their .json", checked, out);
    return kExitOk;
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Fail(Error{ErrorCode::kIo, fmt::format("{}: {}", out, ec.message())});
  json list = json::array();
  std::size_t total = 0;
  auto write = [&](const std::string& file, std::span<const std::uint8_t> bytes) -> Status {
    total += bytes.size();
    return WriteFile(dir / file, bytes);
  };
  for (const Vector& vec : *vectors) {
    const std::string file = vec.name + Extension(vec.kind);
    if (auto st = write(file, vec.bytes); !st) return Fail(st.error());
    Description d = Describe(dir, vec.kind, vec.bytes, vec.how);
    if (!vec.expect.empty()) {
      const std::string error = d.doc.value("error", "");
      if (error.find(vec.expect) == std::string::npos) {
        return Fail(
            Error{ErrorCode::kInternal, fmt::format("write-vectors: {}: error \"{}\" lacks \"{}\"",
                                                    vec.name, error, vec.expect)});
      }
      d.doc["expect"] = vec.expect;
    } else if (d.doc.contains("error")) {
      return Fail(Error{ErrorCode::kInternal, fmt::format("write-vectors: {}: {}", vec.name,
                                                          d.doc["error"].get<std::string>())});
    }
    d.doc["name"] = vec.name;
    d.doc["kind"] = vec.kind;
    d.doc["file"] = file;
    d.doc["note"] = vec.note;
    if (vec.how.allow_draco) d.doc["allow_draco"] = true;
    if (!vec.how.stream_info.empty()) d.doc["stream_info"] = vec.how.stream_info;
    json files = json::array({file, vec.name + ".json"});
    json arrays = json::object();
    for (const auto& [suffix, data] : d.arrays) {
      const std::string f = vec.name + "." + suffix;
      if (auto st = write(f, data); !st) return Fail(st.error());
      files.push_back(f);
      arrays[suffix.substr(0, suffix.find('.'))] = f;
    }
    d.doc["arrays"] = arrays;
    const std::string text = d.doc.dump(1) + "\n";
    if (auto st = write(vec.name + ".json",
                        std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
        !st) {
      return Fail(st.error());
    }
    list.push_back({{"name", vec.name},
                    {"kind", vec.kind},
                    {"file", file},
                    {"corrupt", !vec.expect.empty()},
                    {"files", files}});
  }
  const json manifest = {{"format", "telemesh-vectors"},
                         {"version", 1},
                         {"header_size", codec::kHeaderSize},
                         {"vectors", list}};
  const std::string text = manifest.dump(1) + "\n";
  if (auto st = write("manifest.json",
                      std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
      !st) {
    return Fail(st.error());
  }
  spdlog::info("write-vectors: {} vectors, {} bytes in {}", vectors->size(), total, out);
  return kExitOk;
}

}  // namespace

void RegisterWriteVectors(CLI::App& app) {
  CLI::App* sub = app.add_subcommand(
      "write-vectors",
      "Write binary test vectors of the wire format and mesh codec, with their decoded values");
  auto out = std::make_shared<std::string>("tests/vectors");
  auto check = std::make_shared<bool>(false);
  sub->add_option("--out", *out, "Folder of the vectors")->capture_default_str();
  sub->add_flag("--check", *check,
                "Decode the vectors already in --out and compare them with their .json and "
                "arrays instead of writing");
  OnRun(sub, [out, check] { return RunWriteVectors(*out, *check); });
}

}  // namespace telemesh::app
