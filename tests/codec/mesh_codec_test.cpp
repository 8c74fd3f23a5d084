// The geometry codec (codec/mesh_codec.hpp): every backend round-trips within its documented
// quantization bound, triangles survive exactly after the vertex remap, attributes are exact where
// promised, and malformed input is refused with an error naming the field.
#include "telemesh/codec/mesh_codec.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/gltf.hpp"

namespace telemesh::codec {
namespace {

// A wavy n x n grid (two triangles per cell) with colours, cameras and UVs.
TriangleMesh Grid(int n, std::uint32_t seed = 1) {
  TriangleMesh m;
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      const float fx = static_cast<float>(x) * 0.013f, fy = static_cast<float>(y) * 0.011f;
      m.positions.emplace_back(fx - 0.4f, fy + 0.2f, 1.3f + 0.05f * std::sin(fx * 20 + fy * 7));
      m.colors.push_back({static_cast<std::uint8_t>(byte(rng)), static_cast<std::uint8_t>(x * 3),
                          static_cast<std::uint8_t>(y)});
      m.source_camera.push_back(static_cast<std::uint8_t>((x + y) % 3));
      m.uvs.emplace_back(static_cast<float>(x) / static_cast<float>(n - 1),
                         static_cast<float>(y) / static_cast<float>(n));
    }
  }
  for (int y = 0; y + 1 < n; ++y) {
    for (int x = 0; x + 1 < n; ++x) {
      const auto i = static_cast<std::uint32_t>(y * n + x);
      const auto w = static_cast<std::uint32_t>(n);
      m.triangles.push_back({i, i + 1, i + w});
      m.triangles.push_back({i + 1, i + w + 1, i + w});
    }
  }
  return m;
}

std::vector<std::uint8_t> EncodeOrDie(GeometryEncoder& enc, const TriangleMesh& mesh,
                                      const GeometryConfig& config) {
  std::vector<std::uint8_t> out(
      GeometryEncodeBound(mesh.num_vertices(), mesh.num_triangles(), config));
  auto n = enc.Encode(mesh, config, out);
  EXPECT_TRUE(n.has_value()) << (n ? "" : n.error().message);
  out.resize(n.value_or(0));
  return out;
}

// A triangle rotated so that its smallest index comes first (the index codec may rotate
// triangles; winding is kept).
Triangle Canonical(Triangle t) {
  while (t[0] > t[1] || t[0] > t[2]) t = {t[1], t[2], t[0]};
  return t;
}

Eigen::Vector3f PositionBound(const TriangleMesh& m, int bits) {
  const float levels = static_cast<float>((1u << bits) - 1u);
  // The documented half step, plus float rounding of the dequantization.
  return m.Bounds().Size() / levels / 2.0f + Eigen::Vector3f::Constant(2e-6f);
}

class EveryBackend : public ::testing::TestWithParam<GeometryBackend> {};

TEST_P(EveryBackend, RoundTripWithinTheBound) {
  const TriangleMesh mesh = Grid(40);
  GeometryConfig config;
  config.backend = GetParam();
  config.position_bits = 12;
  config.uv_bits = 10;
  GeometryEncoder enc;
  const auto bytes = EncodeOrDie(enc, mesh, config);
  GeometryDecoder dec;
  TriangleMesh got;
  const Status ok = dec.Decode(bytes, got, {}, /*allow_draco=*/true);
  ASSERT_TRUE(ok.has_value()) << ok.error().message;
  ASSERT_EQ(got.num_triangles(), mesh.num_triangles());
  EXPECT_TRUE(got.normals.empty());
  const bool raw =
      GetParam() == GeometryBackend::kRawLzf || GetParam() == GeometryBackend::kRawZlib;
  const Eigen::Vector3f bound = raw ? Eigen::Vector3f::Zero() : PositionBound(mesh, 12);
  const float uv_bound = raw ? 0.0f : 0.5f / 1023.0f + 1e-6f;

  if (GetParam() == GeometryBackend::kDraco) {
    // Draco orders vertices its own way: match each decoded vertex to the original with the same
    // colour nearest to it. Its quantization grid is a cube: the largest extent on every axis.
    const Eigen::Vector3f cube = Eigen::Vector3f::Constant(bound.maxCoeff());
    ASSERT_GE(got.num_vertices(), mesh.num_vertices() / 2);
    for (std::size_t v = 0; v < got.num_vertices(); ++v) {
      float best = 1e9f;
      std::size_t arg = 0;
      for (std::size_t o = 0; o < mesh.num_vertices(); ++o) {
        const float d = (got.positions[v] - mesh.positions[o]).cwiseAbs().maxCoeff();
        if (d < best && got.colors[v] == mesh.colors[o]) best = d, arg = o;
      }
      EXPECT_TRUE(
          ((got.positions[v] - mesh.positions[arg]).cwiseAbs().array() <= cube.array()).all())
          << "vertex " << v;
      EXPECT_EQ(got.source_camera[v], mesh.source_camera[arg]) << "vertex " << v;
    }
    EXPECT_NEAR(got.Area(), mesh.Area(), mesh.Area() * 1e-2);
    return;
  }
  const auto remap = enc.remap();
  ASSERT_EQ(remap.size(), mesh.num_vertices());
  ASSERT_EQ(got.num_vertices(), mesh.num_vertices());  // every grid vertex is used
  Eigen::Vector3f worst = Eigen::Vector3f::Zero();
  float worst_uv = 0;
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    const std::uint32_t to = remap[v];
    ASSERT_LT(to, got.num_vertices());
    worst = worst.cwiseMax((got.positions[to] - mesh.positions[v]).cwiseAbs());
    worst_uv = std::max(worst_uv, (got.uvs[to] - mesh.uvs[v]).cwiseAbs().maxCoeff());
    ASSERT_EQ(got.colors[to], mesh.colors[v]) << "vertex " << v;
    ASSERT_EQ(got.source_camera[to], mesh.source_camera[v]) << "vertex " << v;
  }
  EXPECT_TRUE((worst.array() <= bound.array()).all()) << worst.transpose();
  EXPECT_LE(worst_uv, uv_bound);
  // Not all zero error: quantization did happen for the lossy ones.
  if (!raw) {
    EXPECT_GT(worst.maxCoeff(), 0.0f);
  }
  std::vector<Triangle> a, b;
  for (const Triangle& t : mesh.triangles)
    a.push_back(Canonical({remap[t[0]], remap[t[1]], remap[t[2]]}));
  for (const Triangle& t : got.triangles) b.push_back(Canonical(t));
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  EXPECT_EQ(a, b);
}

// The backends a decoder may run on untrusted input (draco is not one).
class HardenedBackend : public ::testing::TestWithParam<GeometryBackend> {};

TEST_P(HardenedBackend, EmptyAndOneTriangle) {
  GeometryConfig config;
  config.backend = GetParam();
  GeometryEncoder enc;
  GeometryDecoder dec;
  TriangleMesh got = Grid(3);
  ASSERT_TRUE(dec.Decode(EncodeOrDie(enc, TriangleMesh{}, config), got).has_value());
  EXPECT_TRUE(got.empty());
  EXPECT_TRUE(got.triangles.empty());
  EXPECT_TRUE(got.colors.empty());

  TriangleMesh one;
  one.positions = {{0, 0, 1}, {0.1f, 0, 1}, {0, 0.1f, 1.2f}};
  one.colors = {{1, 2, 3}, {250, 251, 252}, {0, 128, 255}};
  one.triangles = {{0, 1, 2}};
  ASSERT_TRUE(dec.Decode(EncodeOrDie(enc, one, config), got).has_value());
  ASSERT_EQ(got.num_vertices(), 3u);
  ASSERT_EQ(got.num_triangles(), 1u);
  EXPECT_TRUE(got.source_camera.empty());
  EXPECT_TRUE(got.uvs.empty());
  const auto remap = enc.remap();
  for (int v = 0; v < 3; ++v) {
    EXPECT_TRUE(((got.positions[remap[v]] - one.positions[v]).cwiseAbs().array() <=
                 PositionBound(one, config.position_bits).array())
                    .all());
    EXPECT_EQ(got.colors[remap[v]], one.colors[v]);
  }
  EXPECT_EQ(Canonical(got.triangles[0]), Canonical({remap[0], remap[1], remap[2]}));
}

// Every prefix of a valid section is refused (never a crash, never a mesh), and so is the
// section with one byte appended.
TEST_P(HardenedBackend, TruncatedAtEveryLengthIsRefused) {
  GeometryConfig config;
  config.backend = GetParam();
  GeometryEncoder enc;
  auto bytes = EncodeOrDie(enc, Grid(6), config);
  GeometryDecoder dec;
  TriangleMesh got;
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    const Status ok = dec.Decode(std::span(bytes).first(n), got);
    ASSERT_FALSE(ok.has_value()) << "prefix of " << n << " bytes decoded";
    EXPECT_NE(ok.error().message.find("geometry"), std::string::npos) << ok.error().message;
  }
  bytes.push_back(0);
  EXPECT_FALSE(dec.Decode(bytes, got).has_value());
}

std::string TestName(const ::testing::TestParamInfo<GeometryBackend>& p) {
  std::string s(GeometryBackendName(p.param));
  std::replace(s.begin(), s.end(), '+', '_');
  return s;
}
INSTANTIATE_TEST_SUITE_P(Backends, EveryBackend,
                         ::testing::Values(GeometryBackend::kMeshopt, GeometryBackend::kDraco,
                                           GeometryBackend::kRawLzf, GeometryBackend::kRawZlib),
                         TestName);
INSTANTIATE_TEST_SUITE_P(Hardened, HardenedBackend,
                         ::testing::Values(GeometryBackend::kMeshopt, GeometryBackend::kRawLzf,
                                           GeometryBackend::kRawZlib),
                         TestName);

TEST(GeometryCodec, BackendNamesRoundTrip) {
  for (auto b : {GeometryBackend::kMeshopt, GeometryBackend::kDraco, GeometryBackend::kRawLzf,
                 GeometryBackend::kRawZlib}) {
    auto p = ParseGeometryBackend(GeometryBackendName(b));
    ASSERT_TRUE(p.has_value());
    EXPECT_EQ(*p, b);
  }
  auto bad = ParseGeometryBackend("gzip");
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().message,
            "geometry backend \"gzip\" is not one of meshopt, draco, raw+lzf, raw+zlib");
}

TEST(GeometryCodec, HugeCountsAreRefusedFromTheHeader) {
  GeometryEncoder enc;
  auto bytes = EncodeOrDie(enc, Grid(4), {});
  bytes[8] = bytes[9] = bytes[10] = bytes[11] = 0xFF;  // num_vertices = 2^32 - 1
  GeometryDecoder dec;
  TriangleMesh got;
  Status ok = dec.Decode(bytes, got);
  ASSERT_FALSE(ok.has_value());
  EXPECT_EQ(ok.error().code, ErrorCode::kOutOfRange);
  EXPECT_EQ(ok.error().message,
            "geometry header: num_vertices 4294967295 exceeds the limit of 4194304");
  EXPECT_TRUE(got.positions.empty());  // nothing was allocated for it
  auto tri = EncodeOrDie(enc, Grid(4), {});
  GeometryLimits small;
  small.max_triangles = 10;
  ok = dec.Decode(tri, got, small);
  ASSERT_FALSE(ok.has_value());
  EXPECT_EQ(ok.error().message, "geometry header: num_triangles 18 exceeds the limit of 10");
}

TEST(GeometryCodec, CorruptFieldsAreNamed) {
  GeometryEncoder enc;
  const auto good = EncodeOrDie(enc, Grid(4), {});
  GeometryDecoder dec;
  TriangleMesh got;
  auto expect = [&](std::size_t at, std::uint8_t value, std::string_view text) {
    auto b = good;
    b[at] = value;
    const Status ok = dec.Decode(b, got);
    ASSERT_FALSE(ok.has_value()) << text;
    EXPECT_NE(ok.error().message.find(text), std::string::npos) << ok.error().message;
  };
  expect(0, 9, "backend 9 is not 1-4");
  expect(1, 7, "version 7");
  expect(2, 0x80, "attributes 0x80");
  expect(3, 17, "position_bits 17");
  // An index stream whose indices run past the vertices: 4 vertices claimed.
  auto b = good;
  b[8] = 4;
  b[9] = b[10] = b[11] = 0;
  const Status ok = dec.Decode(b, got);
  ASSERT_FALSE(ok.has_value());
  EXPECT_NE(ok.error().message.find("geometry"), std::string::npos) << ok.error().message;
}

TEST(GeometryCodec, ConfigIsChecked) {
  GeometryEncoder enc;
  std::vector<std::uint8_t> out(1 << 16);
  GeometryConfig c;
  c.position_bits = 0;
  auto n = enc.Encode(Grid(3), c, out);
  ASSERT_FALSE(n.has_value());
  EXPECT_EQ(n.error().message, "geometry position_bits 0 is not in 1-16");
  c = {};
  std::vector<std::uint8_t> tiny(10);
  n = enc.Encode(Grid(3), c, tiny);
  ASSERT_FALSE(n.has_value());
  EXPECT_NE(n.error().message.find("below the bound"), std::string::npos);
}

// Fewer colour bits: within half a level of 255 / (2^bits - 1); and the codec sends fewer bytes.
TEST(GeometryCodec, ColourBitsBoundTheError) {
  const TriangleMesh mesh = Grid(30);
  GeometryConfig c;
  c.color_bits = 5;
  GeometryEncoder enc;
  const auto bytes = EncodeOrDie(enc, mesh, c);
  GeometryDecoder dec;
  TriangleMesh got;
  ASSERT_TRUE(dec.Decode(bytes, got).has_value());
  int worst = 0;
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    const Rgb8 a = mesh.colors[v], b = got.colors[enc.remap()[v]];
    worst = std::max({worst, std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b)});
  }
  EXPECT_LE(worst, 5);  // 255 / 31 / 2 = 4.1, and integer rounding
  EXPECT_GT(worst, 0);
  const auto full = EncodeOrDie(enc, mesh, {});
  EXPECT_LT(bytes.size(), full.size());
}

// zstd on top of meshopt decodes to the same mesh; unreferenced vertices are dropped.
TEST(GeometryCodec, ZstdAndDroppedVertices) {
  TriangleMesh mesh = Grid(20);
  mesh.positions.emplace_back(5.0f, 5.0f, 5.0f);  // used by no triangle
  mesh.colors.push_back({});
  mesh.source_camera.push_back(0);
  mesh.uvs.emplace_back(0.5f, 0.5f);
  GeometryEncoder enc;
  GeometryDecoder dec;
  TriangleMesh plain, zstd;
  ASSERT_TRUE(dec.Decode(EncodeOrDie(enc, mesh, {}), plain).has_value());
  EXPECT_EQ(plain.num_vertices(), mesh.num_vertices() - 1);
  EXPECT_EQ(enc.remap().back(), ~0u);
  GeometryConfig z;
  z.zstd_level = 3;
  ASSERT_TRUE(dec.Decode(EncodeOrDie(enc, mesh, z), zstd).has_value());
  EXPECT_EQ(zstd.positions, plain.positions);
  EXPECT_EQ(zstd.triangles, plain.triangles);
  EXPECT_EQ(zstd.colors, plain.colors);
}

// Debian's libdraco carries its own tinygltf: in a program that links both, io's GLB reader must
// still get libtinygltf's (codec/CMakeLists.txt orders them). This program links draco.
TEST(GeometryCodec, GlbReadsBackInAProgramThatLinksDraco) {
  TriangleMesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}};
  mesh.triangles = {{0, 1, 2}};
  mesh.ComputeVertexNormals();
  telemesh::testing::ScratchDir tmp;
  ASSERT_TRUE(io::WriteGlb(tmp.path() / "t.glb", mesh, nullptr));
  auto back = io::ReadGlb(tmp.path() / "t.glb");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->mesh.triangles, mesh.triangles);
  EXPECT_EQ(back->mesh.colors, mesh.colors);
}

}  // namespace
}  // namespace telemesh::codec
