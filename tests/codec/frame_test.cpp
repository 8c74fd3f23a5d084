// The frame codec (codec/frame.hpp): each appearance round-trips (vertex colours exact, the views
// texture within JPEG error inside the crops and black outside), malformed payloads are refused
// naming the field, and one simulated studio frame (kinect-v2 front/back, 1 cm) goes through every
// geometry backend and the views appearance.
#include "telemesh/codec/frame.hpp"

#include <cstdio>

#include <gtest/gtest.h>

#include "telemesh/eval/image_metrics.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/pipeline/capture.hpp"
#include "telemesh/sim/studio.hpp"
#include "telemesh/texture/view_texture.hpp"

namespace telemesh::codec {
namespace {

TriangleMesh SmallMesh() {
  TriangleMesh m;
  for (int i = 0; i < 5; ++i) {
    const float f = static_cast<float>(i);
    m.positions.emplace_back(0.1f * f, 0.05f * f * f, 1.0f + 0.01f * f);
    m.positions.emplace_back(0.1f * f, 0.2f, 1.1f);
    m.colors.push_back({static_cast<std::uint8_t>(50 * i), 7, 200});
    m.colors.push_back({3, static_cast<std::uint8_t>(40 * i), 90});
    m.source_camera.push_back(static_cast<std::uint8_t>(i % 2));
    m.source_camera.push_back(1);
    m.uvs.emplace_back(0.2f * f, 0.1f);
    m.uvs.emplace_back(0.2f * f, 0.9f);
  }
  for (std::uint32_t i = 0; i + 3 < 10; i += 2) {
    m.triangles.push_back({i, i + 2, i + 1});
    m.triangles.push_back({i + 1, i + 2, i + 3});
  }
  return m;
}

// A smooth test card (JPEG-friendly, like a camera image).
ColorImage Card(int w, int h) {
  ColorImage img(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      img(x, y) = {static_cast<std::uint8_t>(x * 255 / w), static_cast<std::uint8_t>(y * 255 / h),
                   static_cast<std::uint8_t>(128 + 60 * std::sin(0.1 * (x + y)))};
    }
  }
  return img;
}

// PSNR inside the regions, and whether every pixel outside them is black.
std::pair<double, bool> CompareTexture(const ColorImage& sent, const DecodedFrame& got) {
  MaskImage inside(sent.width(), sent.height(), 0);
  for (const TextureRegion& r : got.regions) {
    for (int y = r.y; y < r.y + r.height; ++y) {
      for (int x = r.x; x < r.x + r.width; ++x) inside(x, y) = 255;
    }
  }
  bool black = true;
  for (std::size_t p = 0; p < inside.size(); ++p) {
    if (inside.data()[p] == 0) black = black && got.texture.data()[p] == Rgb8{};
  }
  auto db = eval::Psnr(sent.view(), got.texture.view(), inside.view());
  return {db.value_or(0.0), black};
}

TEST(FrameCodec, AppearanceNamesRoundTrip) {
  for (Appearance a : {Appearance::kNone, Appearance::kVertex, Appearance::kViews}) {
    auto p = ParseAppearance(AppearanceName(a));
    ASSERT_TRUE(p.has_value());
    EXPECT_EQ(*p, a);
  }
  auto bad = ParseAppearance("atlas");
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().message, "appearance \"atlas\" is not one of none, vertex, views");
}

TEST(FrameCodec, VertexAndNoneAppearance) {
  const TriangleMesh mesh = SmallMesh();
  FrameEncoder enc;
  FrameDecoder dec;
  std::vector<std::uint8_t> bytes;
  DecodedFrame got;
  FrameConfig config;
  auto sizes = enc.Encode(mesh, {}, {}, config, bytes);
  ASSERT_TRUE(sizes.has_value()) << sizes.error().message;
  EXPECT_EQ(sizes->total(), bytes.size());
  EXPECT_EQ(sizes->appearance, 0u);
  ASSERT_TRUE(dec.Decode(bytes, got).has_value());
  EXPECT_EQ(got.appearance, Appearance::kVertex);
  EXPECT_EQ(got.sizes.geometry, sizes->geometry);
  ASSERT_EQ(got.mesh.colors.size(), mesh.num_vertices());
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    EXPECT_EQ(got.mesh.colors[enc.remap()[v]], mesh.colors[v]);
  }
  EXPECT_TRUE(got.mesh.source_camera.empty());
  EXPECT_TRUE(got.mesh.uvs.empty());
  EXPECT_TRUE(got.texture.empty());

  config.appearance = Appearance::kNone;
  const std::size_t with_colours = bytes.size();
  ASSERT_TRUE(enc.Encode(mesh, {}, {}, config, bytes).has_value());
  EXPECT_LT(bytes.size(), with_colours);
  ASSERT_TRUE(dec.Decode(bytes, got).has_value());
  EXPECT_EQ(got.appearance, Appearance::kNone);
  EXPECT_TRUE(got.mesh.colors.empty());
  EXPECT_EQ(got.mesh.num_triangles(), mesh.num_triangles());
}

TEST(FrameCodec, ViewsTextureWithinJpegErrorAndBlackOutside) {
  const TriangleMesh mesh = SmallMesh();
  const ColorImage texture = Card(160, 64);
  const std::vector<TextureRegion> regions = {{0, 5, 3, 40, 30}, {1, 90, 10, 64, 50}};
  FrameConfig config;
  config.appearance = Appearance::kViews;
  config.jpeg_quality = 90;
  FrameEncoder enc;
  FrameDecoder dec;
  std::vector<std::uint8_t> bytes;
  DecodedFrame got;
  auto sizes = enc.Encode(mesh, texture.view(), regions, config, bytes);
  ASSERT_TRUE(sizes.has_value()) << sizes.error().message;
  EXPECT_GT(sizes->appearance, 8u + 2 * 16u);
  const Status ok = dec.Decode(bytes, got);
  ASSERT_TRUE(ok.has_value()) << ok.error().message;
  EXPECT_EQ(got.regions, regions);
  ASSERT_EQ(got.texture.width(), 160);
  ASSERT_EQ(got.texture.height(), 64);
  const auto [db, black] = CompareTexture(texture, got);
  EXPECT_GT(db, 30.0);
  EXPECT_TRUE(black);
  EXPECT_FALSE(got.uvs_sent);
  EXPECT_TRUE(got.mesh.uvs.empty());
  EXPECT_TRUE(got.mesh.colors.empty());
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    EXPECT_EQ(got.mesh.source_camera[enc.remap()[v]], mesh.source_camera[v]);
  }
  // UVs sent on request; the payload and its buffer are reused (no reallocation once warm).
  config.send_uvs = true;
  ASSERT_TRUE(enc.Encode(mesh, texture.view(), regions, config, bytes).has_value());
  const auto* data = bytes.data();
  const std::size_t capacity = bytes.capacity();
  ASSERT_TRUE(enc.Encode(mesh, texture.view(), regions, config, bytes).has_value());
  EXPECT_EQ(bytes.data(), data);
  EXPECT_EQ(bytes.capacity(), capacity);
  ASSERT_TRUE(dec.Decode(bytes, got).has_value());
  EXPECT_TRUE(got.uvs_sent);
  ASSERT_EQ(got.mesh.uvs.size(), mesh.num_vertices());
  // Lower quality, fewer bytes.
  config.jpeg_quality = 30;
  auto low = enc.Encode(mesh, texture.view(), regions, config, bytes);
  ASSERT_TRUE(low.has_value());
  EXPECT_LT(low->appearance, sizes->appearance);
}

TEST(FrameCodec, BadRegionsAndConfigAreRefused) {
  const ColorImage texture = Card(32, 32);
  FrameConfig config;
  config.appearance = Appearance::kViews;
  FrameEncoder enc;
  std::vector<std::uint8_t> bytes;
  const std::vector<TextureRegion> outside = {{0, 20, 0, 16, 8}};
  auto r = enc.Encode(SmallMesh(), texture.view(), outside, config, bytes);
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error().message,
            "frame region 0 (20, 0, 16 x 8) is empty or outside the 32 x 32 texture");
  config.jpeg_quality = 0;
  r = enc.Encode(SmallMesh(), texture.view(), {}, config, bytes);
  ASSERT_FALSE(r.has_value());
  EXPECT_EQ(r.error().message, "frame jpeg_quality 0 is not in 1-100");
}

// Every prefix of a views frame is refused (never a crash), and fields are named.
TEST(FrameCodec, MalformedPayloadsAreRefused) {
  const ColorImage texture = Card(48, 32);
  const std::vector<TextureRegion> regions = {{0, 0, 0, 16, 16}, {1, 24, 8, 24, 24}};
  FrameConfig config;
  config.appearance = Appearance::kViews;
  FrameEncoder enc;
  std::vector<std::uint8_t> bytes;
  ASSERT_TRUE(enc.Encode(SmallMesh(), texture.view(), regions, config, bytes).has_value());
  FrameDecoder dec;
  DecodedFrame got;
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    ASSERT_FALSE(dec.Decode(std::span(bytes).first(n), got).has_value()) << n << " bytes";
  }
  auto expect = [&](std::size_t at, std::uint8_t value, std::string_view text) {
    auto b = bytes;
    b[at] = value;
    const Status ok = dec.Decode(b, got);
    ASSERT_FALSE(ok.has_value()) << text;
    EXPECT_NE(ok.error().message.find(text), std::string::npos) << ok.error().message;
  };
  expect(0, 0, "frame header: magic");
  expect(4, 2, "frame header: version 2");
  expect(5, 3, "frame header: appearance 3");
  expect(6, 0, "frame header: flags 0x00");
  expect(8, 0xFF, "frame header: geometry_size");
  // The views section starts after the header and geometry: a texture of 65535 x 65535.
  ASSERT_TRUE(dec.Decode(bytes, got).has_value());
  const std::size_t views = kFrameHeaderSize + got.sizes.geometry;
  {
    auto b = bytes;
    b[views] = b[views + 1] = b[views + 2] = b[views + 3] = 0xFF;
    const Status ok = dec.Decode(b, got);
    ASSERT_FALSE(ok.has_value());
    EXPECT_EQ(ok.error().code, ErrorCode::kOutOfRange);
    EXPECT_EQ(ok.error().message,
              "frame views section: texture of 65535 x 65535 pixels exceeds the limit of 33554432");
  }
  expect(views + 4, 200, "region_count 200");
  expect(views + 8 + 4, 40, "frame views region 0: (40, 0, 16 x 16) is empty or outside");
  // A region's JPEG whose size differs from its rectangle.
  expect(views + 8 + 8, 15, "frame views region 0: JPEG of 16 x 16 pixels does not fill");
}

// One studio frame (kinect-v2 front/back, noise on, tsdf 1 cm, views texture), shared by the
// tests below.
class StudioFrame : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const Parallel pool(2);
    auto studio = sim::Studio::Create({}, pool);
    ASSERT_TRUE(studio.has_value()) << studio.error().message;
    rig_ = new Rig((*studio)->rig());
    FrameSet set;
    ASSERT_TRUE((*studio)->Render(30, pool, set).has_value());
    pipeline::CaptureConfig config;
    config.voxel_m = 0.01f;
    config.texture.mode = texture::TextureMode::kViews;
    pipeline::CapturePipeline pipe(*rig_, config);
    result_ = new pipeline::CaptureResult(pipe.Process(set, pool));
    config.texture.mode = texture::TextureMode::kVertex;
    pipeline::CapturePipeline vertex_pipe(*rig_, config);
    vertex_mesh_ = new TriangleMesh(vertex_pipe.Process(set, pool).mesh);
    // Each camera's crop moved into its tile of the texture.
    std::vector<PinholeIntrinsics> sizes;
    for (const SensorCalibration& s : rig_->sensors) sizes.push_back(s.color_camera.intrinsics);
    const texture::TileLayout layout = texture::MakeTileLayout(sizes);
    regions_ = new std::vector<TextureRegion>;
    for (const texture::TextureCrop& c : result_->texturing.views.crops) {
      if (c.rect.empty()) continue;
      const int tx = (c.camera % layout.columns) * layout.tile_width;
      const int ty = (c.camera / layout.columns) * layout.tile_height;
      regions_->push_back(
          {c.camera, tx + c.rect.x0, ty + c.rect.y0, c.rect.width(), c.rect.height()});
    }
  }
  static void TearDownTestSuite() {
    delete regions_;
    delete vertex_mesh_;
    delete result_;
    delete rig_;
  }
  static Rig* rig_;
  static pipeline::CaptureResult* result_;
  static std::vector<TextureRegion>* regions_;
  static TriangleMesh* vertex_mesh_;  // the same frame with vertex colours
};
TriangleMesh* StudioFrame::vertex_mesh_ = nullptr;
Rig* StudioFrame::rig_ = nullptr;
pipeline::CaptureResult* StudioFrame::result_ = nullptr;
std::vector<TextureRegion>* StudioFrame::regions_ = nullptr;

TEST_F(StudioFrame, EveryBackendWithinTheBound) {
  const TriangleMesh& mesh = *vertex_mesh_;
  ASSERT_GT(mesh.num_triangles(), 1000u);
  ASSERT_FALSE(mesh.colors.empty());
  const Eigen::Vector3f extent = mesh.Bounds().Size();
  std::printf("studio 1 cm: %zu vertices, %zu triangles, raw %zu bytes\n", mesh.num_vertices(),
              mesh.num_triangles(), mesh.num_vertices() * 15 + mesh.num_triangles() * 12);
  for (GeometryBackend b : {GeometryBackend::kMeshopt, GeometryBackend::kRawLzf,
                            GeometryBackend::kRawZlib, GeometryBackend::kDraco}) {
    if (!GeometryBackendAvailable(b)) continue;
    FrameConfig config;
    config.geometry.backend = b;
    FrameEncoder enc;
    std::vector<std::uint8_t> bytes;
    auto sizes = enc.Encode(mesh, {}, {}, config, bytes);
    ASSERT_TRUE(sizes.has_value()) << sizes.error().message;
    FrameDecoder dec;
    DecodedFrame got;
    const Status ok = dec.Decode(bytes, got, {}, /*allow_draco=*/true);
    ASSERT_TRUE(ok.has_value()) << ok.error().message;
    std::printf("  %-8s %8zu bytes\n", std::string(GeometryBackendName(b)).c_str(), bytes.size());
    EXPECT_EQ(got.mesh.num_triangles(), mesh.num_triangles());
    if (b == GeometryBackend::kDraco) continue;  // its own vertex order: see mesh_codec_test
    const bool raw = b != GeometryBackend::kMeshopt;
    const Eigen::Vector3f bound =
        raw ? Eigen::Vector3f::Zero()
            : Eigen::Vector3f(extent / 16383.0f / 2.0f + Eigen::Vector3f::Constant(2e-6f));
    Eigen::Vector3f worst = Eigen::Vector3f::Zero();
    for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
      const std::uint32_t to = enc.remap()[v];
      if (to == ~0u) continue;
      worst = worst.cwiseMax((got.mesh.positions[to] - mesh.positions[v]).cwiseAbs());
      ASSERT_EQ(got.mesh.colors[to], mesh.colors[v]);
    }
    EXPECT_TRUE((worst.array() <= bound.array()).all()) << GeometryBackendName(b);
  }
}

TEST_F(StudioFrame, ViewsFrameRebuildsTextureAndReceiverUvs) {
  const TriangleMesh& mesh = result_->mesh;
  ASSERT_EQ(result_->texturing.mode, texture::TextureMode::kViews);
  ASSERT_FALSE(regions_->empty());
  FrameConfig config;
  config.appearance = Appearance::kViews;
  config.jpeg_quality = 90;
  FrameEncoder enc;
  std::vector<std::uint8_t> bytes;
  auto sizes = enc.Encode(mesh, result_->texture.view(), *regions_, config, bytes);
  ASSERT_TRUE(sizes.has_value()) << sizes.error().message;
  FrameDecoder dec;
  DecodedFrame got;
  ASSERT_TRUE(dec.Decode(bytes, got).has_value());
  const auto [db, black] = CompareTexture(result_->texture, got);
  EXPECT_GT(db, 30.0);
  EXPECT_TRUE(black);
  std::printf("studio 1 cm views q90: geometry %zu + appearance %zu bytes, %.1f dB\n",
              sizes->geometry, sizes->appearance, db);
  // The receiver's UVs from the decoded mesh land within a texel of the sender's.
  auto rig = io::ParseRigJson(io::RigToJson(*rig_));
  ASSERT_TRUE(rig.has_value());
  ASSERT_TRUE(texture::ComputeReceiverUvs(got.mesh, texture::UvCamerasFromRig(*rig)).has_value());
  float worst = 0;
  for (std::size_t v = 0; v < mesh.num_vertices(); ++v) {
    const std::uint32_t to = enc.remap()[v];
    if (to == ~0u) continue;
    worst =
        std::max(worst, (got.mesh.uvs[to] - mesh.uvs[v])
                            .cwiseProduct(Eigen::Vector2f(static_cast<float>(got.texture.width()),
                                                          static_cast<float>(got.texture.height())))
                            .cwiseAbs()
                            .maxCoeff());
  }
  EXPECT_LT(worst, 1.0f);
  config.jpeg_quality = 75;
  auto q75 = enc.Encode(mesh, result_->texture.view(), *regions_, config, bytes);
  ASSERT_TRUE(q75.has_value());
  std::printf("studio 1 cm views q75: geometry %zu + appearance %zu bytes\n", q75->geometry,
              q75->appearance);
}

}  // namespace
}  // namespace telemesh::codec
