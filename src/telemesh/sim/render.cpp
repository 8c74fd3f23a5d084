#include "telemesh/sim/render.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "telemesh/core/raster.hpp"
#include "telemesh/sim/random.hpp"

namespace telemesh::sim {
namespace {

using Eigen::Vector2f;
using Eigen::Vector3f;

constexpr std::uint32_t kNone = kNoTriangle;
constexpr int kBand = 16;       // rows per raster band (bands run in parallel, each owns its rows)
constexpr float kNear = 0.02f;  // near plane, metres
constexpr float kDistortedEps = 1e-3f;

bool SameCamera(const CameraModel& a, const CameraModel& b) {
  const PinholeIntrinsics &p = a.intrinsics, &q = b.intrinsics;
  const Distortion &d = a.distortion, &e = b.distortion;
  return p.width == q.width && p.height == q.height && p.fx == q.fx && p.fy == q.fy &&
         p.cx == q.cx && p.cy == q.cy && d.k1 == e.k1 && d.k2 == e.k2 && d.p1 == e.p1 &&
         d.p2 == e.p2 && d.k3 == e.k3 && d.k4 == e.k4 && d.k5 == e.k5 && d.k6 == e.k6;
}

// Möller–Trumbore (1997) ray/triangle intersection for the ray (rx, ry, 1) from the camera centre:
// t is then the depth z. Returns the barycentrics of v1 and v2.
struct Hit {
  float z, b1, b2;
};
inline Hit IntersectRay(const Vector3f& v0, const Vector3f& v1, const Vector3f& v2, float rx,
                        float ry) {
  const Vector3f d(rx, ry, 1.0f);
  const Vector3f e1 = v1 - v0, e2 = v2 - v0;
  const Vector3f p = d.cross(e2);
  const float det = e1.dot(p);
  if (std::abs(det) < 1e-20f) return {0.0f, -1.0f, -1.0f};
  const float inv = 1.0f / det;
  const Vector3f s = -v0;
  const float b1 = s.dot(p) * inv;
  const Vector3f q = s.cross(e1);
  const float b2 = d.dot(q) * inv;
  return {e2.dot(q) * inv, b1, b2};
}

}  // namespace

// Brown–Conrady distortion (OpenCV form) of normalized coordinates, in float for the vertex loop.
// Beyond 1.3 times the image's largest radius the polynomial may fold back; there it continues
// radially with the edge's factor.
Vector2f ViewRenderer::LensF::Apply(float x, float y) const {
  if (!on) return {x, y};
  const float r2 = x * x + y * y;
  const auto radial = [this](float q) {
    return (1.0f + q * (k1 + q * (k2 + q * k3))) / (1.0f + q * (k4 + q * (k5 + q * k6)));
  };
  if (r2 > r2_max) {
    const float f = radial(r2_max);
    return {x * f, y * f};
  }
  const float f = radial(r2);
  return {x * f + 2.0f * p1 * x * y + p2 * (r2 + 2.0f * x * x),
          y * f + p1 * (r2 + 2.0f * y * y) + 2.0f * p2 * x * y};
}

namespace {

inline bool Inside(const Hit& h, float eps) {
  return h.b1 >= -eps && h.b2 >= -eps && h.b1 + h.b2 <= 1.0f + eps;
}

}  // namespace

void ViewRenderer::Prepare(const CameraModel& camera) {
  if (prepared_ && SameCamera(camera, camera_)) return;
  camera_ = camera;
  rays_ = BuildRayTable(camera);
  ray_inv_norm_.resize(rays_.size());
  for (std::size_t i = 0; i < rays_.size(); ++i)
    ray_inv_norm_[i] = 1.0f / std::sqrt(rays_[i].squaredNorm() + 1.0f);
  const PinholeIntrinsics& k = camera.intrinsics;
  grid_w_ = k.width;
  grid_h_ = k.height;
  const Distortion& d = camera.distortion;
  lens_ = {!d.IsZero(),
           static_cast<float>(d.k1),
           static_cast<float>(d.k2),
           static_cast<float>(d.p1),
           static_cast<float>(d.p2),
           static_cast<float>(d.k3),
           static_cast<float>(d.k4),
           static_cast<float>(d.k5),
           static_cast<float>(d.k6),
           0.0f};
  float r2 = 0.0f;
  ray_lo_ = Vector2f::Constant(1e30f);
  ray_hi_ = Vector2f::Constant(-1e30f);
  for (const Vector2f& r : rays_) {
    r2 = std::max(r2, r.squaredNorm());
    ray_lo_ = ray_lo_.cwiseMin(r);
    ray_hi_ = ray_hi_.cwiseMax(r);
  }
  lens_.r2_max = 1.3f * r2;
  // Widen the view's bounds a little for chunk culling: a chunk that close to the edge may still
  // hold a triangle whose straight-edged rasterization reaches a pixel.
  const Vector2f pad = 0.05f * (ray_hi_ - ray_lo_) + Vector2f::Constant(0.02f);
  ray_lo_ -= pad;
  ray_hi_ += pad;
  const std::size_t n = static_cast<std::size_t>(grid_w_) * static_cast<std::size_t>(grid_h_);
  zbuf_.assign(n, 0.0f);
  ids_.assign(n, kNone);
  bins_.assign(static_cast<std::size_t>((grid_h_ + kBand - 1) / kBand), {});
  color_cache_valid_ = false;
  static_valid_ = false;
  prepared_ = true;
}

bool ViewRenderer::ChunkInView(const Aabb& bounds, const Transform3f& T_cam_world,
                               const Vector2f& lo, const Vector2f& hi) {
  // Conservative: the box is out only when all eight corners lie outside one side of the view
  // pyramid (x / z and y / z outside the ray table's bounds) or in front of the near plane.
  int out[5] = {0, 0, 0, 0, 0};
  for (int k = 0; k < 8; ++k) {
    const Vector3f c(k & 1 ? bounds.max.x() : bounds.min.x(),
                     k & 2 ? bounds.max.y() : bounds.min.y(),
                     k & 4 ? bounds.max.z() : bounds.min.z());
    const Vector3f p = T_cam_world.R * c + T_cam_world.t;
    out[0] += p.z() < kNear;
    out[1] += p.x() < lo.x() * p.z();
    out[2] += p.x() > hi.x() * p.z();
    out[3] += p.y() < lo.y() * p.z();
    out[4] += p.y() > hi.y() * p.z();
  }
  for (const int n : out)
    if (n == 8) return false;
  return true;
}

bool ViewRenderer::CellWindows(const SceneGeometry& scene, const Transform3f& T_cam_world) {
  // Luebke & Georges (1995): a cell seen through a portal is seen only within the portal's screen
  // bounds, intersected along the chain of portals from the camera's cell. Conservative: a portal
  // that reaches behind the near plane keeps the whole window.
  const Eigen::Vector3f eye = T_cam_world.Inverse().t;
  std::uint32_t start = 0;
  while (start < scene.cells.size() && !scene.cells[start].Contains(eye)) ++start;
  if (start == scene.cells.size()) return false;
  cell_window_.assign(scene.cells.size(), Eigen::Vector4f(1, 1, -1, -1));
  const auto widen = [this](std::uint32_t cell, const Vector2f& lo, const Vector2f& hi) {
    Eigen::Vector4f& w = cell_window_[cell];
    if (w.x() > w.z()) {
      w = Eigen::Vector4f(lo.x(), lo.y(), hi.x(), hi.y());
    } else {
      w = Eigen::Vector4f(std::min(w.x(), lo.x()), std::min(w.y(), lo.y()), std::max(w.z(), hi.x()),
                          std::max(w.w(), hi.y()));
    }
  };
  struct Visit {
    std::uint32_t cell, from;
    Vector2f lo, hi;
    int depth;
  };
  std::vector<Visit> stack = {{start, start, ray_lo_, ray_hi_, 0}};
  widen(start, ray_lo_, ray_hi_);
  while (!stack.empty()) {
    const Visit v = stack.back();
    stack.pop_back();
    if (v.depth >= 4) continue;
    for (const ScenePortal& p : scene.portals) {
      if (p.a != v.cell && p.b != v.cell) continue;
      const std::uint32_t next = p.a == v.cell ? p.b : p.a;
      if (next == v.from && v.depth > 0) continue;  // not back the way we came
      Vector2f lo = Vector2f::Constant(1e30f), hi = Vector2f::Constant(-1e30f);
      int behind = 0;
      for (int k = 0; k < 8; ++k) {
        const Vector3f c(k & 1 ? p.opening.max.x() : p.opening.min.x(),
                         k & 2 ? p.opening.max.y() : p.opening.min.y(),
                         k & 4 ? p.opening.max.z() : p.opening.min.z());
        const Vector3f q = T_cam_world.R * c + T_cam_world.t;
        if (q.z() < kNear) {
          ++behind;
          continue;
        }
        const Vector2f n(q.x() / q.z(), q.y() / q.z());
        lo = lo.cwiseMin(n);
        hi = hi.cwiseMax(n);
      }
      if (behind == 8) continue;
      if (behind > 0) {  // straddles the near plane: anything in the window may be through it
        lo = v.lo;
        hi = v.hi;
      }
      // A few pixels' margin: straight-edged rasterization of distorted triangles may reach a
      // pixel or so beyond the exact rays.
      lo -= Vector2f::Constant(0.01f);
      hi += Vector2f::Constant(0.01f);
      lo = lo.cwiseMax(v.lo);
      hi = hi.cwiseMin(v.hi);
      if (lo.x() > hi.x() || lo.y() > hi.y()) continue;
      widen(next, lo, hi);
      stack.push_back({next, v.cell, lo, hi, v.depth + 1});
    }
  }
  return true;
}

void ViewRenderer::EnsureAdjacency(const SceneGeometry& scene) {
  if (adjacency_triangles_ == scene.triangles.size() &&
      vertex_tri_start_.size() == scene.positions.size() + 1)
    return;
  const std::size_t nv = scene.positions.size();
  vertex_tri_start_.assign(nv + 1, 0);
  for (const Triangle& t : scene.triangles)
    for (const std::uint32_t v : t) ++vertex_tri_start_[v + 1];
  for (std::size_t v = 0; v < nv; ++v) vertex_tri_start_[v + 1] += vertex_tri_start_[v];
  vertex_tris_.resize(vertex_tri_start_[nv]);
  std::vector<std::uint32_t> fill(vertex_tri_start_.begin(), vertex_tri_start_.end() - 1);
  for (std::size_t t = 0; t < scene.triangles.size(); ++t)
    for (const std::uint32_t v : scene.triangles[t])
      vertex_tris_[fill[v]++] = static_cast<std::uint32_t>(t);
  adjacency_triangles_ = scene.triangles.size();
}

void ViewRenderer::Rasterize(const SceneGeometry& scene, const Transform3d& T_world_cam,
                             const Parallel& pool) {
  raster_T_world_cam_ = T_world_cam;
  const Transform3f T_cam_world = T_world_cam.Inverse().cast<float>();
  const auto fx = static_cast<float>(camera_.intrinsics.fx),
             fy = static_cast<float>(camera_.intrinsics.fy);
  const auto cx = static_cast<float>(camera_.intrinsics.cx),
             cy = static_cast<float>(camera_.intrinsics.cy);
  const LensF lens = lens_;
  const std::size_t nv = scene.positions.size();
  cam_.resize(nv);
  proj_.resize(nv);
  const auto transform = [&](std::size_t i) {
    const Vector3f p = T_cam_world.R * scene.positions[i] + T_cam_world.t;
    cam_[i] = p;
    if (p.z() >= kNear) {
      const float iz = 1.0f / p.z();
      const Vector2f q = lens.Apply(p.x() * iz, p.y() * iz);
      proj_[i] = Vector3f(fx * q.x() + cx, fy * q.y() + cy, iz);
    } else {
      proj_[i] = Vector3f(0.0f, 0.0f, -1.0f);
    }
  };
  // Chunked scenes: only the chunks whose bounds reach into the view are transformed and set up;
  // the triangles of the others stay culled (tri_y_ = -1), which is what they would be anyway.
  const bool chunked = !scene.chunks.empty();
  visible_chunks_.clear();
  if (chunked) {
    const bool portals = !scene.cells.empty() && CellWindows(scene, T_cam_world);
    for (std::size_t c = 0; c < scene.chunks.size(); ++c) {
      const SceneChunk& ch = scene.chunks[c];
      Vector2f lo = ray_lo_, hi = ray_hi_;
      if (portals) {
        const Eigen::Vector4f& w = cell_window_[ch.cell];
        if (w.x() > w.z()) continue;  // a cell the camera does not see
        lo = {w.x(), w.y()};
        hi = {w.z(), w.w()};
      }
      if (ChunkInView(ch.bounds, T_cam_world, lo, hi))
        visible_chunks_.push_back(static_cast<std::uint32_t>(c));
    }
    pool.For(0, static_cast<std::int64_t>(visible_chunks_.size()), 1,
             [&](std::int64_t c0, std::int64_t c1) {
               for (auto c = c0; c < c1; ++c) {
                 const SceneChunk& ch = scene.chunks[visible_chunks_[static_cast<std::size_t>(c)]];
                 for (std::size_t i = ch.first_vertex; i < ch.first_vertex + ch.vertex_count; ++i)
                   transform(i);
               }
             });
  } else {
    pool.For(0, static_cast<std::int64_t>(nv), 8192, [&](std::int64_t b0, std::int64_t b1) {
      for (auto i = static_cast<std::size_t>(b0); i < static_cast<std::size_t>(b1); ++i)
        transform(i);
    });
  }
  // Triangle setup: cull back faces and triangles outside the grid; record the rows each one
  // covers. Triangles crossing the near plane are clipped later and conservatively span every row.
  const std::size_t nt = scene.triangles.size();
  tri_y_.resize(2 * nt);
  planes_.resize(nt);
  big_.resize(nt);
  bary_.resize(2 * nt);
  const int gw = grid_w_, gh = grid_h_;
  const auto setup = [&](std::size_t t) {
    const Triangle& tri = scene.triangles[t];
    const Vector3f &a = cam_[tri[0]], &b = cam_[tri[1]], &c = cam_[tri[2]];
    tri_y_[2 * t] = -1;
    if (a.z() < kNear && b.z() < kNear && c.z() < kNear) return;
    const Vector3f normal = (b - a).cross(c - a);
    if (normal.dot(a) >= 0.0f) return;  // facing away (or edge-on)
    const Vector3f unit = normal.normalized();
    planes_[t] = Eigen::Vector4f(unit.x(), unit.y(), unit.z(), unit.dot(a));
    // Barycentrics of the point t * ray on the plane (derived from p - v0 = b1 e1 + b2 e2):
    // b1 = ((p - v0) x e2) . n / |n|^2, b2 = (e1 x (p - v0)) . n / |n|^2, linear in p = t * ray.
    const Vector3f e1 = b - a, e2 = c - a;
    const float inv_nn = 1.0f / normal.squaredNorm();
    const Vector3f u1 = e2.cross(normal) * inv_nn, u2 = normal.cross(e1) * inv_nn;
    bary_[2 * t] = Eigen::Vector4f(u1.x(), u1.y(), u1.z(), a.cross(e2).dot(normal) * inv_nn);
    bary_[2 * t + 1] = Eigen::Vector4f(u2.x(), u2.y(), u2.z(), e1.cross(a).dot(normal) * inv_nn);
    const Vector3f &pa = proj_[tri[0]], &pb = proj_[tri[1]], &pc = proj_[tri[2]];
    big_[t] = 1;
    if (pa.z() < 0 || pb.z() < 0 || pc.z() < 0) {
      tri_y_[2 * t] = 0;
      tri_y_[2 * t + 1] = gh - 1;
      return;
    }
    const float umin = std::min({pa.x(), pb.x(), pc.x()}),
                umax = std::max({pa.x(), pb.x(), pc.x()});
    const float vmin = std::min({pa.y(), pb.y(), pc.y()}),
                vmax = std::max({pa.y(), pb.y(), pc.y()});
    if (umax < 0.0f || umin > static_cast<float>(gw - 1) || vmax < 0.0f ||
        vmin > static_cast<float>(gh - 1))
      return;
    const int y0 = std::max(0, static_cast<int>(std::ceil(vmin)));
    const int y1 = std::min(gh - 1, static_cast<int>(std::floor(vmax)));
    const int x0 = static_cast<int>(std::ceil(umin)), x1 = static_cast<int>(std::floor(umax));
    if (y0 > y1 ||
        x0 > x1) {  // covers no pixel centre: not rasterized, but a distorted ray may still hit it
      tri_y_[2 * t] = -2;
      return;
    }
    tri_y_[2 * t] = y0;
    tri_y_[2 * t + 1] = y1;
    // Large on screen: its straight edges may stray from the curved (distorted) ones by a
    // fraction of a pixel.
    big_[t] = (umax - umin > 8.0f || vmax - vmin > 8.0f) ? 1 : 0;
  };
  triangles_set_up_ = nt;
  if (chunked) {
    triangles_set_up_ = 0;
    for (const std::uint32_t c : visible_chunks_)
      triangles_set_up_ += scene.chunks[c].triangle_count;
    std::fill(tri_y_.begin(), tri_y_.end(), -1);
    pool.For(0, static_cast<std::int64_t>(visible_chunks_.size()), 1,
             [&](std::int64_t c0, std::int64_t c1) {
               for (auto c = c0; c < c1; ++c) {
                 const SceneChunk& ch = scene.chunks[visible_chunks_[static_cast<std::size_t>(c)]];
                 for (std::size_t t = ch.first_triangle; t < ch.first_triangle + ch.triangle_count;
                      ++t)
                   setup(t);
               }
             });
  } else {
    pool.For(0, static_cast<std::int64_t>(nt), 8192, [&](std::int64_t b0, std::int64_t b1) {
      for (auto t = static_cast<std::size_t>(b0); t < static_cast<std::size_t>(b1); ++t) setup(t);
    });
  }
  // Static triangles (the room) seen from an unchanged pose give the same visibility every frame:
  // keep their z-buffer and ids, start each frame from that, and rasterize only the moving ones.
  // Triangles are drawn in index order either way (static first), so the result is identical to
  // drawing everything.
  const std::size_t nstatic = std::min(scene.static_triangles, nt);
  const bool use_static =
      nstatic > 0 && static_valid_ && static_scene_ == static_cast<const void*>(&scene) &&
      static_count_ == nstatic && static_T_.R == T_world_cam.R && static_T_.t == T_world_cam.t;
  const bool build_static = nstatic > 0 && !use_static;
  if (build_static) {
    static_zbuf_.resize(zbuf_.size());
    static_ids_.resize(ids_.size());
  }
  for (auto& bin : bins_) bin.clear();
  for (std::size_t t = use_static ? nstatic : 0; t < nt; ++t) {
    if (tri_y_[2 * t] < 0) continue;
    const int b0 = tri_y_[2 * t] / kBand, b1 = tri_y_[2 * t + 1] / kBand;
    for (int b = b0; b <= b1; ++b)
      bins_[static_cast<std::size_t>(b)].push_back(static_cast<std::uint32_t>(t));
  }
  const VisibilityTarget grid{gw, gh, zbuf_.data(), ids_.data()};
  const double dfx = camera_.intrinsics.fx, dfy = camera_.intrinsics.fy;
  pool.For(0, static_cast<std::int64_t>(bins_.size()), 1, [&](std::int64_t b0, std::int64_t b1) {
    for (auto b = static_cast<int>(b0); b < static_cast<int>(b1); ++b) {
      const int row0 = b * kBand, row1 = std::min(gh, row0 + kBand);
      const std::size_t off = static_cast<std::size_t>(row0) * static_cast<std::size_t>(gw);
      const std::size_t len = static_cast<std::size_t>(row1 - row0) * static_cast<std::size_t>(gw);
      const auto o = static_cast<std::ptrdiff_t>(off);
      if (use_static) {
        std::copy_n(static_zbuf_.begin() + o, len, zbuf_.begin() + o);
        std::copy_n(static_ids_.begin() + o, len, ids_.begin() + o);
      } else {
        std::fill_n(zbuf_.begin() + o, len, 0.0f);
        std::fill_n(ids_.begin() + o, len, kNone);
      }
      bool snapshot = !build_static;
      const auto take_snapshot = [&] {
        std::copy_n(zbuf_.begin() + o, len, static_zbuf_.begin() + o);
        std::copy_n(ids_.begin() + o, len, static_ids_.begin() + o);
        snapshot = true;
      };
      for (const std::uint32_t t : bins_[static_cast<std::size_t>(b)]) {
        if (!snapshot && t >= nstatic) take_snapshot();
        const Triangle& tri = scene.triangles[t];
        const Vector3f &pa = proj_[tri[0]], &pb = proj_[tri[1]], &pc = proj_[tri[2]];
        if (pa.z() > 0 && pb.z() > 0 && pc.z() > 0) {
          RasterTriangle({pa.x(), pa.y(), pa.z()}, {pb.x(), pb.y(), pb.z()},
                         {pc.x(), pc.y(), pc.z()}, t, row0, row1, grid);
          continue;
        }
        // Sutherland–Hodgman clipping against z = near, then a fan of at most two triangles.
        const Vector3f in[3] = {cam_[tri[0]], cam_[tri[1]], cam_[tri[2]]};
        Vector3f poly[4];
        const int n = ClipNear(in, kNear, poly);
        ScreenVertex s[4];
        for (int i = 0; i < n; ++i) {
          const double iz = 1.0 / poly[i].z();
          const Vector2f q = lens.Apply(static_cast<float>(poly[i].x() * iz),
                                        static_cast<float>(poly[i].y() * iz));
          s[i] = {dfx * q.x() + camera_.intrinsics.cx, dfy * q.y() + camera_.intrinsics.cy, iz};
        }
        for (int i = 1; i + 1 < n; ++i) RasterTriangle(s[0], s[i], s[i + 1], t, row0, row1, grid);
      }
      if (!snapshot) take_snapshot();
    }
  });
  if (build_static) {
    static_valid_ = true;
    static_scene_ = &scene;
    static_count_ = nstatic;
    static_T_ = T_world_cam;
  }
}

void ViewRenderer::RenderDepth(const SceneGeometry& scene, const CameraModel& camera,
                               const Transform3d& T_world_cam, const Parallel& pool,
                               DepthView& out) {
  Prepare(camera);
  if (!camera.distortion.IsZero()) EnsureAdjacency(scene);
  Rasterize(scene, T_world_cam, pool);
  const int w = camera.intrinsics.width, h = camera.intrinsics.height;
  out.depth.Resize(w, h);
  out.labels.Resize(w, h);
  out.cos_incidence.Resize(w, h);
  out.albedo.Resize(w, h);
  const bool distorted = !camera.distortion.IsZero();
  pool.For(0, h, 8, [&](std::int64_t y0, std::int64_t y1) {
    for (auto y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        const std::size_t i =
            static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
        const Vector2f r = rays_[i];
        const int gx = x, gy = y;  // the visibility grid is the image (distorted vertices)
        std::uint32_t id = ids_[i];
        if (id == kNone) {
          out.depth.data()[i] = 0.0f;
          out.labels.data()[i] = kBodyIndexNone;
          out.cos_incidence.data()[i] = 0.0f;
          out.albedo.data()[i] = 0.0f;
          continue;
        }
        const std::size_t g = static_cast<std::size_t>(gy) * static_cast<std::size_t>(grid_w_) +
                              static_cast<std::size_t>(gx);
        // With distortion the grid drew straight edges where the true ones curve. On small
        // triangles (< 8 px) the two differ by < 1e-2 px (distortion curvature ~1e-4 / px), so the
        // sampled triangle is the hit. On large ones, a pixel whose four neighbours hold the same
        // plane is inside; otherwise test exactly. Neighbours on the same plane (the tiles of a
        // wall) count as the same: the plane gives the same depth.
        const auto same = [&](std::uint32_t other) {
          if (other == id) return true;
          if (other == kNone) return false;
          return (planes_[other] - planes_[id]).cwiseAbs().maxCoeff() < 1e-6f;
        };
        if (distorted && big_[id] &&
            !(gx > 0 && gy > 0 && gx + 1 < grid_w_ && gy + 1 < grid_h_ && same(ids_[g - 1]) &&
              same(ids_[g + 1]) && same(ids_[g - static_cast<std::size_t>(grid_w_)]) &&
              same(ids_[g + static_cast<std::size_t>(grid_w_)]))) {
          const Triangle& tri = scene.triangles[id];
          Hit hit = IntersectRay(cam_[tri[0]], cam_[tri[1]], cam_[tri[2]], r.x(), r.y());
          if (!Inside(hit, kDistortedEps)) {
            // The ray hits a neighbour of the sampled triangle (often one too small to hold a grid
            // sample): try the triangles around its vertices first, then those seen by the samples
            // around and their neighbours. If none is hit (not seen here yet), the pixel gets no
            // measurement rather than a wrong depth.
            std::uint32_t best = kNone;
            float best_z = 0.0f;
            const auto try_triangle = [&](std::uint32_t cand) {
              if (tri_y_[2 * static_cast<std::size_t>(cand)] == -1)
                return;  // culled: facing away or off-grid
              const Triangle& ct = scene.triangles[cand];
              const Hit ch = IntersectRay(cam_[ct[0]], cam_[ct[1]], cam_[ct[2]], r.x(), r.y());
              if (Inside(ch, kDistortedEps) && ch.z > 0 && (best == kNone || ch.z < best_z)) {
                best = cand;
                best_z = ch.z;
              }
            };
            const auto try_around = [&](std::uint32_t seen) {
              for (const std::uint32_t v : scene.triangles[seen])
                for (std::uint32_t k = vertex_tri_start_[v]; k < vertex_tri_start_[v + 1]; ++k)
                  try_triangle(vertex_tris_[k]);
            };
            try_around(id);
            for (int ring = 1; ring <= 2 && best == kNone; ++ring) {
              for (int dy = -ring; dy <= ring; ++dy) {
                for (int dx = -ring; dx <= ring; ++dx) {
                  if (std::max(std::abs(dx), std::abs(dy)) != ring) continue;
                  const int qx = gx + dx, qy = gy + dy;
                  if (qx < 0 || qy < 0 || qx >= grid_w_ || qy >= grid_h_) continue;
                  const std::uint32_t seen =
                      ids_[static_cast<std::size_t>(qy) * static_cast<std::size_t>(grid_w_) +
                           static_cast<std::size_t>(qx)];
                  if (seen == kNone || seen == id) continue;
                  try_triangle(seen);
                  try_around(seen);
                }
              }
            }
            id = best;
            if (id == kNone) {
              out.depth.data()[i] = 0.0f;
              out.labels.data()[i] = kBodyIndexNone;
              out.cos_incidence.data()[i] = 0.0f;
              out.albedo.data()[i] = 0.0f;
              continue;
            }
          }
        }
        // Ray-plane intersection: z = (n . v0) / (n . ray) for the ray (rx, ry, 1).
        const Eigen::Vector4f& pl = planes_[id];
        const float nd = pl.x() * r.x() + pl.y() * r.y() + pl.z();
        const float z = nd != 0.0f ? pl.w() / nd : 0.0f;
        const bool hit = z > 0.0f;
        out.depth.data()[i] = hit ? z : 0.0f;
        out.labels.data()[i] = hit ? scene.labels[id] : kBodyIndexNone;
        out.cos_incidence.data()[i] = hit ? std::abs(nd) * ray_inv_norm_[i] : 0.0f;
        out.albedo.data()[i] = hit ? MaterialLuminance(scene.materials[id]) : 0.0f;
      }
    }
  });
}

void ViewRenderer::RenderColor(const SceneGeometry& scene, const CameraModel& camera,
                               const Transform3d& T_world_cam, const Lighting& lighting,
                               float noise_dn, std::uint64_t noise_key, const Parallel& pool,
                               ColorImage& out) {
  Prepare(camera);
  Rasterize(scene, T_world_cam, pool);
  ShadeColor(scene, lighting, noise_dn, noise_key, pool, out);
}

void ViewRenderer::ShadeColor(const SceneGeometry& scene, const Lighting& lighting, float noise_dn,
                              std::uint64_t noise_key, const Parallel& pool, ColorImage& out) {
  const CameraModel& camera = camera_;
  const int w = camera.intrinsics.width, h = camera.intrinsics.height;
  out.Resize(w, h);
  const auto same_light = [](const Lighting& a, const Lighting& b) {
    return a.key_dir == b.key_dir && a.key == b.key && a.fill_dir == b.fill_dir &&
           a.fill == b.fill && a.ambient == b.ambient;
  };
  const bool reuse = color_cache_valid_ && color_cache_scene_ == static_cast<const void*>(&scene) &&
                     color_cache_T_.R == raster_T_world_cam_.R &&
                     color_cache_T_.t == raster_T_world_cam_.t &&
                     same_light(color_cache_lighting_, lighting);
  const std::size_t npix = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  if (!reuse || color_cache_id_.size() != npix) {
    color_cache_id_.assign(npix, kNone);
    color_cache_.resize(npix);
  }
  color_cache_valid_ = true;
  color_cache_scene_ = &scene;
  color_cache_T_ = raster_T_world_cam_;
  color_cache_lighting_ = lighting;
  const std::uint32_t static_tris = static_cast<std::uint32_t>(scene.static_triangles);
  const Vector3f key = lighting.key_dir.normalized(), fill = lighting.fill_dir.normalized();
  // Noise per pixel: a 32-bit hash of the pixel index and the key picks a value from a table of the
  // triangular distribution's quantiles (2^16 of them), in the colours' 1/64 fixed point; the
  // quantization below then stays in integers.
  if (noise_dn > 0 && noise_table_dn_ != noise_dn) {
    noise_table_.resize(65536);
    for (int k = 0; k < 65536; ++k) {
      const float p = (static_cast<float>(k) + 0.5f) * (1.0f / 65536.0f);
      noise_table_[static_cast<std::size_t>(k)] =
          static_cast<std::int16_t>(std::lround(64.0f * noise_dn * TriangularQuantile(p)));
    }
    noise_table_dn_ = noise_dn;
  }
  const std::int16_t* const noise_table = noise_dn > 0 ? noise_table_.data() : nullptr;
  const std::uint32_t key32 = Hash32(static_cast<std::uint32_t>(noise_key ^ (noise_key >> 32)));
  // Shades a pixel whose triangle has no cached colour: x64 fixed point, before noise.
  const auto shade = [&](std::uint32_t id, const Vector2f& r) {
    const Triangle& tri = scene.triangles[id];
    const Eigen::Vector4f& pl = planes_[id];
    const Eigen::Vector4f &u1 = bary_[2 * id], &u2 = bary_[2 * id + 1];
    const float nd = pl.x() * r.x() + pl.y() * r.y() + pl.z();
    const float t = nd != 0.0f ? pl.w() / nd : 0.0f;
    // Colour blends at most a pixel's footprint across a silhouette: clamp the barycentrics to
    // the triangle.
    float b1 = std::clamp(t * (u1.x() * r.x() + u1.y() * r.y() + u1.z()) - u1.w(), 0.0f, 1.0f);
    float b2 = std::clamp(t * (u2.x() * r.x() + u2.y() * r.y() + u2.z()) - u2.w(), 0.0f, 1.0f);
    if (b1 + b2 > 1.0f) {
      const float s = 1.0f / (b1 + b2);
      b1 *= s;
      b2 *= s;
    }
    const float b0 = 1.0f - b1 - b2;
    const Vector3f p =
        b0 * scene.texture[tri[0]] + b1 * scene.texture[tri[1]] + b2 * scene.texture[tri[2]];
    // Interpolated normals are not renormalized: on these small triangles they are unit to
    // within 1e-3.
    const Vector3f n =
        b0 * scene.normals[tri[0]] + b1 * scene.normals[tri[1]] + b2 * scene.normals[tri[2]];
    const float light = lighting.ambient + lighting.key * std::max(0.0f, n.dot(key)) +
                        lighting.fill * std::max(0.0f, n.dot(fill));
    const Vector3f c = Albedo(scene.materials[id], p, scene.styles[id]) * (light * 255.0f * 64.0f);
    const auto fixed = [](float v) {
      return static_cast<std::uint16_t>(std::clamp(v + 0.5f, 0.0f, 65535.0f));
    };
    return std::array<std::uint16_t, 3>{fixed(c.x()), fixed(c.y()), fixed(c.z())};
  };
  // Plain pointers: the byte stores to the image may alias anything, so members read through
  // `this` would be reloaded for every pixel.
  const Vector2f* const rays = rays_.data();
  const std::uint32_t* const ids = ids_.data();
  std::uint32_t* const cache_ids = color_cache_id_.data();
  std::array<std::uint16_t, 3>* const cache = color_cache_.data();
  std::uint8_t* const pixels = reinterpret_cast<std::uint8_t*>(out.data());
  static_assert(sizeof(Rgb8) == 3);
  pool.For(0, h, 8, [&](std::int64_t y0, std::int64_t y1) {
    const std::size_t end = static_cast<std::size_t>(y1) * static_cast<std::size_t>(w);
    for (std::size_t i = static_cast<std::size_t>(y0) * static_cast<std::size_t>(w); i < end; ++i) {
      std::uint8_t* const px = pixels + 3 * i;
      const std::uint32_t id = ids[i];
      if (id == kNone) {
        px[0] = px[1] = px[2] = 0;  // background
        continue;
      }
      if (id >= static_tris || cache_ids[i] != id) {
        cache[i] = shade(id, rays[i]);
        cache_ids[i] = id < static_tris ? id : kNone;
      }
      const std::array<std::uint16_t, 3> c = cache[i];
      const int noise =
          noise_table ? noise_table[Hash32(static_cast<std::uint32_t>(i) ^ key32) >> 16] : 0;
      // floor(v / 64 + noise + 0.5), clamped
      const auto q = [noise](std::uint16_t v) {
        return static_cast<std::uint8_t>(
            std::clamp((static_cast<int>(v) + noise + 32) >> 6, 0, 255));
      };
      px[0] = q(c[0]);
      px[1] = q(c[1]);
      px[2] = q(c[2]);
    }
  });
}

}  // namespace telemesh::sim
