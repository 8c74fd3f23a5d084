// Map updates and the scan state (codec/map_update.hpp): block meshes round-trip within the
// quantization bound of their box with the same triangles and colours, removed blocks carry no
// geometry, and malformed payloads are refused naming the field and value.
#include "telemesh/codec/map_update.hpp"

#include <algorithm>
#include <array>
#include <cstring>

#include <gtest/gtest.h>

#include "telemesh/core/little_endian.hpp"

namespace telemesh::codec {
namespace {

// A wavy patch of `n` x `n` vertices inside the block `key` of 8 voxels of 2 cm, with colours.
TriangleMesh BlockPatch(const MapBlockKey& key, int n, float phase) {
  TriangleMesh m;
  const float side = 0.16f;
  const Eigen::Vector3f origin(static_cast<float>(key.x) * side, static_cast<float>(key.y) * side,
                               static_cast<float>(key.z) * side);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const float u = static_cast<float>(i) / static_cast<float>(n - 1);
      const float v = static_cast<float>(j) / static_cast<float>(n - 1);
      m.positions.push_back(
          origin + Eigen::Vector3f(side * u, side * v, 0.08f + 0.03f * std::sin(6 * u + phase)));
      m.colors.push_back({static_cast<std::uint8_t>(255 * u), static_cast<std::uint8_t>(255 * v),
                          static_cast<std::uint8_t>(i * 7 + j)});
    }
  }
  const auto at = [n](int i, int j) { return static_cast<std::uint32_t>(j * n + i); };
  for (int j = 0; j + 1 < n; ++j) {
    for (int i = 0; i + 1 < n; ++i) {
      m.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      m.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  }
  return m;
}

std::vector<std::uint8_t> Geometry(const TriangleMesh& mesh, const GeometryConfig& config) {
  std::vector<std::uint8_t> out(
      GeometryEncodeBound(mesh.num_vertices(), mesh.num_triangles(), config));
  GeometryEncoder encoder;
  auto n = encoder.Encode(mesh, config, out);
  EXPECT_TRUE(n.has_value()) << (n ? "" : n.error().message);
  out.resize(n ? *n : 0);
  return out;
}

// Triangles as index triples rotated to start at their smallest index (winding kept), sorted:
// equal for the same triangles in any order.
std::vector<std::array<std::uint32_t, 3>> Canonical(const std::vector<Triangle>& tris,
                                                    const std::vector<std::uint32_t>& map) {
  std::vector<std::array<std::uint32_t, 3>> out;
  for (const auto& t : tris) {
    std::array<std::uint32_t, 3> c = {map[t[0]], map[t[1]], map[t[2]]};
    std::rotate(c.begin(), std::min_element(c.begin(), c.end()), c.end());
    out.push_back(c);
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(MapUpdate, BlocksRoundTripWithinTheirBoxAndRemovedBlocksCarryNoGeometry) {
  GeometryConfig config;
  config.position_bits = 12;
  config.send_source_camera = false;
  config.send_uvs = false;
  const MapBlockKey a{0, 0, 0}, b{-3, 2, 7}, c{5, -1, -2};
  const TriangleMesh ma = BlockPatch(a, 6, 0.0f), mb = BlockPatch(b, 9, 1.0f);
  const auto ga = Geometry(ma, config), gb = Geometry(mb, config);
  const std::vector<MapBlockEntry> entries = {
      {a, BlockOp::kAdded, 3, ga}, {b, BlockOp::kChanged, 9, gb}, {c, BlockOp::kRemoved, 9, {}}};
  std::vector<std::uint8_t> payload;
  ASSERT_TRUE(WriteMapUpdate({0.02f, 8, 9}, entries, payload));
  EXPECT_EQ(payload.size(), MapUpdateSize(entries));
  EXPECT_EQ(MapPayloadMagic(payload), kMapUpdateMagic);

  MapUpdateDecoder decoder;
  DecodedMapUpdate out;
  ASSERT_TRUE(decoder.Decode(payload, out));
  EXPECT_FLOAT_EQ(out.info.voxel_m, 0.02f);
  EXPECT_EQ(out.info.block_voxels, 8);
  EXPECT_EQ(out.info.store_version, 9u);
  ASSERT_EQ(out.blocks.size(), 3u);
  EXPECT_EQ(out.blocks[0].key, a);
  EXPECT_EQ(out.blocks[1].key, b);
  EXPECT_EQ(out.blocks[2].key, c);
  EXPECT_EQ(out.blocks[0].op, BlockOp::kAdded);
  EXPECT_EQ(out.blocks[1].op, BlockOp::kChanged);
  EXPECT_EQ(out.blocks[2].op, BlockOp::kRemoved);
  EXPECT_EQ(out.blocks[1].version, 9u);
  EXPECT_TRUE(out.blocks[2].mesh.positions.empty());
  for (int k = 0; k < 2; ++k) {
    const TriangleMesh& sent = k == 0 ? ma : mb;
    const TriangleMesh& got = out.blocks[static_cast<std::size_t>(k)].mesh;
    ASSERT_EQ(got.num_vertices(), sent.num_vertices());
    ASSERT_EQ(got.num_triangles(), sent.num_triangles());
    // Every decoded vertex lies within half a step of a sent one (a block box of at most 16 cm
    // quantized to 12 bits: 20 µm).
    Eigen::Vector3f lo = sent.positions[0], hi = lo;
    for (const auto& p : sent.positions) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const float bound = (hi - lo).maxCoeff() / 4095.0f / 2.0f * 1.01f + 1e-7f;
    float worst = 0;
    std::vector<std::uint32_t> nearest(got.num_vertices());
    for (std::size_t i = 0; i < got.num_vertices(); ++i) {
      float best = 1e9f;
      for (std::size_t j = 0; j < sent.num_vertices(); ++j) {
        const float d = (got.positions[i] - sent.positions[j]).cwiseAbs().maxCoeff();
        if (d < best) {
          best = d;
          nearest[i] = static_cast<std::uint32_t>(j);
        }
      }
      worst = std::max(worst, best);
      EXPECT_EQ(got.colors[i], sent.colors[nearest[i]]);
    }
    EXPECT_LE(worst, bound) << "block " << k;
    EXPECT_LT(bound, 25e-6f);
    // Same triangles, whatever order the codec put the vertices in.
    std::vector<std::uint32_t> identity(sent.num_vertices());
    for (std::size_t j = 0; j < identity.size(); ++j) identity[j] = static_cast<std::uint32_t>(j);
    EXPECT_EQ(Canonical(got.triangles, nearest), Canonical(sent.triangles, identity))
        << "block " << k;
  }
}

TEST(MapUpdate, WriterRefusesInconsistentEntries) {
  const auto g = Geometry(BlockPatch({1, 1, 1}, 3, 0.0f), {});
  std::vector<std::uint8_t> out;
  auto error = [&](const MapUpdateInfo& info, std::vector<MapBlockEntry> e) {
    auto st = WriteMapUpdate(info, e, out);
    return st ? std::string() : st.error().message;
  };
  EXPECT_EQ(error({0.02f, 8, 1}, {{{1, 2, 3}, BlockOp::kRemoved, 1, g}}),
            "map update: block (1, 2, 3) removed carries geometry");
  EXPECT_EQ(error({0.02f, 8, 1}, {{{1, 2, 3}, BlockOp::kAdded, 1, {}}}),
            "map update: block (1, 2, 3) added lacks geometry");
  EXPECT_EQ(error({0.02f, 8, 1},
                  {{{1, 2, 3}, BlockOp::kAdded, 1, g}, {{1, 2, 3}, BlockOp::kRemoved, 1, {}}}),
            "map update: block (1, 2, 3) is listed twice");
  EXPECT_EQ(error({0.0f, 8, 1}, {}), "map update: voxel_m 0 is not a positive size");
}

// Re-parses `payload` after `edit` and returns the error message ("" when it parses).
template <typename Edit>
std::string ParseError(std::vector<std::uint8_t> payload, Edit edit) {
  edit(payload);
  MapUpdateDecoder decoder;
  DecodedMapUpdate out;
  auto st = decoder.Decode(payload, out);
  return st ? std::string() : st.error().message;
}

TEST(MapUpdate, DecoderRefusesMalformedPayloadsNamingTheField) {
  const auto g = Geometry(BlockPatch({0, 0, 0}, 4, 0.0f), {});
  std::vector<std::uint8_t> good;
  ASSERT_TRUE(WriteMapUpdate({0.02f, 8, 4},
                             std::vector<MapBlockEntry>{{{0, 0, 0}, BlockOp::kAdded, 4, g},
                                                        {{1, 0, 0}, BlockOp::kRemoved, 4, {}}},
                             good));
  EXPECT_EQ(ParseError(good, [](auto&) {}), "");
  EXPECT_EQ(ParseError(good, [](auto& p) { p[0] = 'X'; }),
            "map update: magic: 0x554D4D58 is not 0x554D4D54 (\"TMMU\")");
  EXPECT_EQ(ParseError(good, [](auto& p) { p[4] = 2; }), "map update: version: 2 is not 1");
  EXPECT_EQ(ParseError(good, [](auto& p) { Store32(p.data() + 12, 1000000); }),
            "map update: block_count: 1000000 blocks need at least 28000000 bytes, " +
                std::to_string(good.size() - kMapUpdateHeaderSize) + " left");
  EXPECT_EQ(ParseError(good, [](auto& p) { Store32(p.data() + 12, 5u << 20); }),
            "map update: block_count: 5242880 exceeds the limit of 1048576");
  EXPECT_EQ(ParseError(good, [](auto& p) { p.pop_back(); }),
            "map update: block 1: header at byte " +
                std::to_string(good.size() - kMapBlockHeaderSize) + " runs past the end");
  EXPECT_EQ(ParseError(good, [](auto& p) { p.push_back(0); }),
            "map update: 1 bytes after the last of 2 blocks");
  EXPECT_EQ(ParseError(good, [](auto& p) { p[kMapUpdateHeaderSize + 12] = 7; }),
            "map update: block 0 (0, 0, 0): op: 7 is not 1 (added), 2 (changed) or 3 (removed)");
  // The second block given the first one's key.
  const std::size_t second = kMapUpdateHeaderSize + kMapBlockHeaderSize + g.size();
  EXPECT_EQ(ParseError(good, [&](auto& p) { p[second] = 0; }),
            "map update: block 1 (0, 0, 0) is listed twice");
  EXPECT_EQ(
      ParseError(good, [&](auto& p) { Store32(p.data() + kMapUpdateHeaderSize + 24, 1u << 30); }),
      "map update: block 0 (0, 0, 0): geometry_size: 1073741824 bytes but " +
          std::to_string(good.size() - kMapUpdateHeaderSize - kMapBlockHeaderSize) + " left");
  // A broken geometry section is named with its block.
  const std::string geometry_error =
      ParseError(good, [](auto& p) { p[kMapUpdateHeaderSize + kMapBlockHeaderSize] = 9; });
  EXPECT_EQ(geometry_error.rfind("map update: block 0 (0, 0, 0): ", 0), 0u) << geometry_error;
  // Draco is never decoded from a map update.
  const std::string draco_error =
      ParseError(good, [](auto& p) { p[kMapUpdateHeaderSize + kMapBlockHeaderSize] = 2; });
  EXPECT_NE(draco_error, "");
}

TEST(ScanState, RoundTripsAndRefusesBadSizes) {
  ScanState s;
  s.frame_index = 123456789012ull;
  s.tracking = TrackingState::kRelocalised;
  s.paused = true;
  s.fused = true;
  s.T_world_cam[3] = 1.25f;
  s.T_world_cam[7] = -0.5f;
  s.fx = 525.0f;
  s.fy = 524.5f;
  s.cx = 319.5f;
  s.cy = 239.5f;
  s.width = 640;
  s.height = 480;
  s.frames_fused = 99;
  s.frames_lost = 2;
  s.trajectory = {0, 0, 0, 0.1f, 0.2f, 0.3f};
  s.jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3, 0xFF, 0xD9};
  std::vector<std::uint8_t> payload;
  ASSERT_TRUE(WriteScanState(s, payload));
  EXPECT_EQ(payload.size(), kScanStateHeaderSize + 6 * 4 + s.jpeg.size());
  EXPECT_EQ(MapPayloadMagic(payload), kScanStateMagic);
  ScanState got;
  ASSERT_TRUE(ParseScanState(payload, got));
  EXPECT_EQ(got.frame_index, s.frame_index);
  EXPECT_EQ(got.tracking, TrackingState::kRelocalised);
  EXPECT_TRUE(got.paused);
  EXPECT_TRUE(got.fused);
  EXPECT_EQ(0, std::memcmp(got.T_world_cam, s.T_world_cam, sizeof s.T_world_cam));
  EXPECT_EQ(got.fx, s.fx);
  EXPECT_EQ(got.cy, s.cy);
  EXPECT_EQ(got.width, 640);
  EXPECT_EQ(got.height, 480);
  EXPECT_EQ(got.frames_fused, 99u);
  EXPECT_EQ(got.frames_lost, 2u);
  EXPECT_EQ(got.trajectory, s.trajectory);
  EXPECT_EQ(got.jpeg, s.jpeg);

  auto error = [&](auto edit) {
    std::vector<std::uint8_t> p = payload;
    edit(p);
    ScanState out;
    auto st = ParseScanState(p, out);
    return st ? std::string() : st.error().message;
  };
  EXPECT_EQ(
      error([](auto& p) { p.pop_back(); }),
      "scan state: 2 trajectory points and a 9-byte JPEG need 149 bytes, the payload has 148");
  EXPECT_EQ(error([](auto& p) { p[5] = 3; }),
            "scan state: tracking: 3 is not 0 (ok), 1 (lost) or 2 (relocalised)");
  EXPECT_EQ(error([](auto& p) { Store32(p.data() + 108, 1u << 20); }),
            "scan state: trajectory_points: 1048576 exceeds the limit of 65536");
  EXPECT_EQ(error([](auto& p) { p[kScanStateHeaderSize + 24] = 0; }),
            "scan state: jpeg: does not start with the JPEG marker FF D8");
  EXPECT_EQ(error([](auto& p) { Store32(p.data() + 16, 0x7FC00000u); }),
            "scan state: T_world_cam[0] is not finite");
  s.trajectory.push_back(1.0f);
  EXPECT_FALSE(WriteScanState(s, payload));
}

}  // namespace
}  // namespace telemesh::codec
