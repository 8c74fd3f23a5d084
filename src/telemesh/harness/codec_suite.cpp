// bench codec: what one mesh frame costs on the wire, per stream tier and per geometry backend,
// against the seeds' lossless baselines and the libraries with their own defaults.
//   - tiers: the studio person (two Kinect v2, 1920x1080 colour, noise on) through each tier of the
//     ladder (pipeline/stream_tiers.hpp) as the sender encodes it and a viewer decodes it: bytes,
//     Mbit/s at 30 fps, Chamfer of the decoded mesh to the surface the cameras see
//     (chamfer_mm_visible), the largest vertex displacement by the codec (codec_error_mm), texture
//     PSNR of the decoded crops against the sent ones, encode and decode time on one core;
//   - the real person (uva_kinect_person_360, two views as in the telepresence suite): the same,
//     scored against the undecoded mesh (chamfer_mm_vs_undecoded);
//   - backends: the 5 mm studio mesh with vertex colours through meshopt and draco, the seeds'
//     raw+lzf (seed 000) and raw+zlib (seed 003), and meshoptimizer's codecs on unquantized float
//     vertices (the library with its defaults); seed 000's published 506,692 bytes per frame.
#include <chrono>
#include <cmath>

#include <fmt/format.h>
#include <meshoptimizer.h>

#include "telemesh/codec/frame.hpp"
#include "telemesh/core/bvh.hpp"
#include "telemesh/eval/image_metrics.hpp"
#include "telemesh/eval/surface_metrics.hpp"
#include "telemesh/harness/internal/telepresence.hpp"
#include "telemesh/harness/scoring.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/pipeline/stream.hpp"

namespace telemesh::harness {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Per-frame samples of one row set (case, system, variant).
struct Samples {
  std::vector<double> bytes, geometry, appearance, encode_ms, decode_ms, error_mm, psnr, chamfer;
  ScoreSum scores;

  void Report(BenchReport& report, const std::string& case_name, const std::string& system,
              const std::string& variant) const {
    if (bytes.empty()) return;
    const double b = Summarize(bytes).median;
    report.Add(case_name, system, "bytes_per_frame", b, "B", variant);
    report.Add(case_name, system, "mbit_per_s_30fps", b * 8 * 30 / 1e6, "Mbit/s", variant);
    if (!geometry.empty()) {
      report.Add(case_name, system, "geometry_bytes", Summarize(geometry).median, "B", variant);
      report.Add(case_name, system, "appearance_bytes", Summarize(appearance).median, "B", variant);
    }
    report.Add(case_name, system, "encode_ms", Summarize(encode_ms).median, "ms", variant);
    report.Add(case_name, system, "decode_ms", Summarize(decode_ms).median, "ms", variant);
    if (!error_mm.empty()) {
      report.Add(case_name, system, "codec_error_mm", Summarize(error_mm).max, "mm", variant);
    }
    if (!psnr.empty()) {
      report.Add(case_name, system, "texture_psnr_db", Summarize(psnr).median, "dB", variant);
    }
    if (!chamfer.empty()) {
      report.Add(case_name, system, "chamfer_mm_vs_undecoded", Summarize(chamfer).median, "mm",
                 variant);
    }
    if (scores.n > 0) {
      const auto k = static_cast<double>(scores.n);
      report.Add(case_name, system, "chamfer_mm_visible", 1000 * scores.seen.chamfer_m / k, "mm",
                 variant);
      report.Add(case_name, system, "fscore_5mm_visible", scores.f5_seen / k, "", variant);
    }
  }
};

// Largest distance between an input vertex and where the codec put it.
double MaxDisplacementMm(const TriangleMesh& before, const TriangleMesh& after,
                         std::span<const std::uint32_t> remap) {
  double worst = 0;
  for (std::size_t i = 0; i < remap.size() && i < before.positions.size(); ++i) {
    if (remap[i] == ~0u || remap[i] >= after.positions.size()) continue;
    worst = std::max(worst,
                     static_cast<double>((before.positions[i] - after.positions[remap[i]]).norm()));
  }
  return 1000 * worst;
}

// PSNR of the decoded texture's regions against the texture that was sent.
std::optional<double> RegionPsnr(const ColorImage& sent, const codec::DecodedFrame& frame) {
  if (frame.texture.empty() || sent.width() != frame.texture.width() ||
      sent.height() != frame.texture.height()) {
    return std::nullopt;
  }
  MaskImage mask(sent.width(), sent.height());
  mask.Fill(0);
  for (const codec::TextureRegion& r : frame.regions) {
    for (int y = r.y; y < r.y + r.height; ++y) {
      for (int x = r.x; x < r.x + r.width; ++x) mask(x, y) = 255;
    }
  }
  auto db = eval::Psnr(sent.view(), frame.texture.view(), mask.view());
  if (!db) return std::nullopt;
  return *db;
}

// The tiers of the ladder on frame sets of one rig: every tier reconstructs, encodes, is decoded
// as a viewer decodes it and scored.
struct TierItem {
  const Rig* rig = nullptr;
  const FrameSet* set = nullptr;
  const TriangleMesh* visible = nullptr;  // null: score against the undecoded mesh
};

void RunTiers(const SuiteContext& ctx, const std::string& case_name,
              const std::vector<TierItem>& items, BenchReport& report) {
  const std::vector<pipeline::StreamTier> tiers = pipeline::DefaultTiers();
  std::vector<Samples> samples(tiers.size());
  std::unique_ptr<pipeline::StreamSender> sender_ptr;
  pipeline::StreamReceiver receiver;
  pipeline::ReceivedFrame received;
  const Rig* rig = nullptr;
  for (std::size_t f = 0; f < items.size(); ++f) {
    if (items[f].rig != rig) {  // a sender per rig, as each capture PC has one
      rig = items[f].rig;
      sender_ptr = std::make_unique<pipeline::StreamSender>(*rig, pipeline::SenderConfig{});
      for (const pipeline::SharedMessage& m : sender_ptr->StreamInfoMessages()) {
        auto parsed = codec::ParseMessage(*m, {});
        if (parsed) (void)receiver.OnMessage(*parsed, received);
      }
    }
    pipeline::StreamSender& sender = *sender_ptr;
    for (std::uint32_t t = 0; t < tiers.size(); ++t) {
      pipeline::SharedMessage message;
      pipeline::SenderTierStats stats;
      // Reconstruction on the whole pool; the codec's share is its own stats.encode_ms (one thread:
      // the encoder runs on the calling thread).
      if (auto st = sender.ProcessTier(t, *items[f].set, ctx.pool, 0, message, stats); !st) {
        ctx.Warn(fmt::format("bench codec: {} tier {}: {}", case_name, tiers[t].name,
                             st.error().message));
        continue;
      }
      auto parsed = codec::ParseMessage(*message, {});
      if (!parsed) continue;
      const auto t0 = Clock::now();
      auto decoded = receiver.OnMessage(*parsed, received);
      const double decode_ms = MsSince(t0);
      if (!decoded || !*decoded) {
        ctx.Warn(fmt::format("bench codec: {} tier {}: decode failed: {}", case_name, tiers[t].name,
                             decoded ? "no frame" : decoded.error().message));
        continue;
      }
      Samples& s = samples[t];
      s.bytes.push_back(static_cast<double>(stats.bytes));
      s.geometry.push_back(static_cast<double>(received.frame.sizes.geometry));
      s.appearance.push_back(static_cast<double>(received.frame.sizes.appearance));
      s.encode_ms.push_back(stats.encode_ms);
      s.decode_ms.push_back(decode_ms);
      const pipeline::CaptureResult* undecoded = sender.last_result(t);
      s.error_mm.push_back(
          MaxDisplacementMm(undecoded->mesh, received.frame.mesh, sender.last_remap(t)));
      if (const ColorImage* sent = sender.last_texture(t)) {
        if (auto db = RegionPsnr(*sent, received.frame)) s.psnr.push_back(*db);
      }
      if (!items[f].visible) {
        if (!received.frame.mesh.triangles.empty() && !undecoded->mesh.triangles.empty()) {
          const eval::SurfaceMetricsConfig mc{
              .samples = 100000, .seed = 1, .thresholds_m = {0.005}};
          s.chamfer.push_back(
              1000 *
              eval::CompareMeshes(received.frame.mesh, undecoded->mesh, mc, ctx.pool).chamfer_m);
        }
      } else {
        s.scores.Add(received.frame.mesh, *items[f].visible, *items[f].visible, ctx.pool);
      }
    }
    ctx.Progress(case_name, static_cast<std::int64_t>(f + 1),
                 static_cast<std::int64_t>(items.size()));
  }
  for (std::uint32_t t = 0; t < tiers.size(); ++t) {
    samples[t].Report(report, case_name, "telemesh", tiers[t].name);
  }
}

// meshoptimizer's codecs as the library offers them, on the mesh as it is: float positions and
// RGBA8 colours in one vertex, 32-bit indices; lossless.
struct MeshoptDefaults {
  struct Vertex {
    float x, y, z;
    std::uint8_t r, g, b, a;
  };
  std::vector<Vertex> vertices, decoded_vertices;
  std::vector<std::uint32_t> decoded_indices;
  std::vector<std::uint8_t> vbuf, ibuf;

  std::size_t Encode(const TriangleMesh& mesh) {
    vertices.resize(mesh.num_vertices());
    for (std::size_t i = 0; i < vertices.size(); ++i) {
      const Eigen::Vector3f& p = mesh.positions[i];
      const Rgb8 c = mesh.colors.empty() ? Rgb8{} : mesh.colors[i];
      vertices[i] = {p.x(), p.y(), p.z(), c.r, c.g, c.b, 255};
    }
    vbuf.resize(meshopt_encodeVertexBufferBound(vertices.size(), sizeof(Vertex)));
    vbuf.resize(meshopt_encodeVertexBuffer(vbuf.data(), vbuf.size(), vertices.data(),
                                           vertices.size(), sizeof(Vertex)));
    const std::size_t index_count = mesh.num_triangles() * 3;
    ibuf.resize(meshopt_encodeIndexBufferBound(index_count, vertices.size()));
    ibuf.resize(meshopt_encodeIndexBuffer(ibuf.data(), ibuf.size(), mesh.triangles.data()->data(),
                                          index_count));
    return vbuf.size() + ibuf.size();
  }
  bool Decode(std::size_t num_vertices, std::size_t num_triangles) {
    decoded_vertices.resize(num_vertices);
    decoded_indices.resize(num_triangles * 3);
    return meshopt_decodeVertexBuffer(decoded_vertices.data(), num_vertices, sizeof(Vertex),
                                      vbuf.data(), vbuf.size()) == 0 &&
           meshopt_decodeIndexBuffer(decoded_indices.data(), decoded_indices.size(), ibuf.data(),
                                     ibuf.size()) == 0;
  }
};

// The 5 mm studio mesh with vertex colours through each geometry backend and the peers.
void RunBackends(const SuiteContext& ctx, const StudioCapture& capture, BenchReport& report) {
  const std::string case_name = "studio-5mm/backends";
  pipeline::CaptureConfig cc;
  cc.voxel_m = 0.005f;
  cc.texture.mode = texture::TextureMode::kVertex;
  pipeline::CapturePipeline pipe(capture.rig, cc);
  pipeline::CaptureResult result;
  struct Backend {
    std::string system, variant;
    codec::GeometryConfig config;
  };
  std::vector<Backend> backends;
  codec::GeometryConfig g;
  g.position_bits = 14;
  backends.push_back({"telemesh", "meshopt", g});
  g.zstd_level = 3;
  backends.push_back({"telemesh", "meshopt+zstd", g});
  g = {};
  g.backend = codec::GeometryBackend::kDraco;
  g.position_bits = 14;
  if (codec::GeometryBackendAvailable(g.backend)) {
    backends.push_back({"telemesh", "draco", g});
    g.position_bits = 11;  // draco_encoder's defaults: 11-bit positions, 8-bit colours
    backends.push_back({"draco", "library defaults (qp 11)", g});
  }
  g = {};
  g.backend = codec::GeometryBackend::kRawLzf;
  backends.push_back({"seed-000", "raw+lzf", g});
  g.backend = codec::GeometryBackend::kRawZlib;
  backends.push_back({"seed-003", "raw+zlib", g});
  std::vector<Samples> samples(backends.size());
  Samples meshopt_defaults;
  codec::GeometryEncoder encoder;
  codec::GeometryDecoder decoder;
  std::vector<std::uint8_t> out;
  TriangleMesh decoded;
  MeshoptDefaults peer;
  for (std::size_t i = 0; i < capture.evaluated.size(); ++i) {
    pipe.Process(capture.sets[capture.evaluated[i]], ctx.pool, result);
    const TriangleMesh& mesh = result.mesh;
    const TriangleMesh& visible = capture.visible[i];
    for (std::size_t b = 0; b < backends.size(); ++b) {
      const codec::GeometryConfig& config = backends[b].config;
      out.resize(codec::GeometryEncodeBound(mesh.num_vertices(), mesh.num_triangles(), config));
      double encode_ms = 1e30, decode_ms = 1e30;
      std::size_t bytes = 0;
      bool ok = true;
      for (int rep = 0; rep < 3 && ok; ++rep) {  // best of three: the codec, not the machine
        const auto t0 = Clock::now();
        auto n = encoder.Encode(mesh, config, out);
        encode_ms = std::min(encode_ms, MsSince(t0));
        if (!n) {
          ctx.Warn(fmt::format("bench codec: {} {}: {}", case_name, backends[b].variant,
                               n.error().message));
          ok = false;
          break;
        }
        bytes = *n;
        const auto t1 = Clock::now();
        auto st = decoder.Decode(std::span(out).first(bytes), decoded, {}, /*allow_draco=*/true);
        decode_ms = std::min(decode_ms, MsSince(t1));
        if (!st) {
          ctx.Warn(fmt::format("bench codec: {} {}: decode: {}", case_name, backends[b].variant,
                               st.error().message));
          ok = false;
        }
      }
      if (!ok) continue;
      Samples& s = samples[b];
      s.bytes.push_back(static_cast<double>(bytes));
      s.encode_ms.push_back(encode_ms);
      s.decode_ms.push_back(decode_ms);
      if (!encoder.remap().empty()) {
        s.error_mm.push_back(MaxDisplacementMm(mesh, decoded, encoder.remap()));
      }
      s.scores.Add(decoded, visible, visible, ctx.pool);
    }
    {
      double encode_ms = 1e30, decode_ms = 1e30;
      std::size_t bytes = 0;
      bool ok = true;
      for (int rep = 0; rep < 3; ++rep) {
        const auto t0 = Clock::now();
        bytes = peer.Encode(mesh);
        encode_ms = std::min(encode_ms, MsSince(t0));
        const auto t1 = Clock::now();
        ok = peer.Decode(mesh.num_vertices(), mesh.num_triangles()) && ok;
        decode_ms = std::min(decode_ms, MsSince(t1));
      }
      if (ok) {
        meshopt_defaults.bytes.push_back(static_cast<double>(bytes));
        meshopt_defaults.encode_ms.push_back(encode_ms);
        meshopt_defaults.decode_ms.push_back(decode_ms);
        meshopt_defaults.error_mm.push_back(0.0);  // lossless by construction; checked in tests
      }
    }
    ctx.Progress(case_name, static_cast<std::int64_t>(i + 1),
                 static_cast<std::int64_t>(capture.evaluated.size()));
  }
  for (std::size_t b = 0; b < backends.size(); ++b) {
    samples[b].Report(report, case_name, backends[b].system, backends[b].variant);
  }
  meshopt_defaults.Report(report, case_name, "meshoptimizer", "library defaults (float vertices)");
  BenchRecord published{case_name,
                        "seed-000",
                        "bytes_per_frame",
                        506692,
                        "B",
                        true,
                        "mesh + texture + audio, LZF (Table 2)"};
  report.Add(published);
  if (!result.mesh.empty()) {
    report.input()["backends_mesh"] = {
        {"voxel_m", 0.005},
        {"vertices", result.mesh.num_vertices()},
        {"triangles", result.mesh.num_triangles()},
        {"raw_bytes", result.mesh.num_vertices() * 15 + result.mesh.num_triangles() * 12}};
  }
}

}  // namespace

Status RunCodecSuite(const SuiteContext& ctx, BenchReport& report) {
  const int frames = ctx.options.quick ? 3 : 12;
  sim::StudioConfig studio;  // kinect-v2, front-back, wave, noise on
  studio.color = sim::ColorMode::kNative;
  ctx.Info(fmt::format("bench codec: rendering {} studio frame sets with colour", frames));
  TELEMESH_ASSIGN_OR_RETURN(const StudioCapture capture, RenderStudio(studio, frames, 1, ctx.pool));
  report.input()["studio"] = {{"profile", studio.profile},
                              {"rig", studio.rig},
                              {"motion", "wave"},
                              {"colour", "native (1920x1080 per camera)"},
                              {"frames", frames}};
  {
    std::vector<TierItem> items;
    for (std::size_t i = 0; i < capture.evaluated.size(); ++i) {
      items.push_back({&capture.rig, &capture.sets[capture.evaluated[i]], &capture.visible[i]});
    }
    ctx.Info("bench codec: the studio person through every tier");
    RunTiers(ctx, "studio/tiers", items, report);
  }
  ctx.Info("bench codec: the 5 mm studio mesh through every geometry backend");
  RunBackends(ctx, capture, report);

  const std::vector<std::size_t> starts =
      ctx.options.quick ? std::vector<std::size_t>{0} : std::vector<std::size_t>{0, 10, 20};
  auto pairs = LoadRealPersonPairs(ctx.options, starts);
  if (!pairs) {
    ctx.Warn(fmt::format("bench codec: real-person case skipped: {}", pairs.error().message));
    return {};
  }
  report.input()["real_person"] = {
      {"dataset", "uva_kinect_person_360"}, {"rig_frames", "k, k+50"}, {"k", starts}};
  std::vector<TierItem> items;
  for (const RealPersonPair& p : *pairs) items.push_back({&p.rig, &p.set, nullptr});
  ctx.Info("bench codec: the real person through every tier");
  RunTiers(ctx, "uva-person/tiers", items, report);
  return {};
}

}  // namespace telemesh::harness
