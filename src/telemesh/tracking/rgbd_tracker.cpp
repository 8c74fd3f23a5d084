#include "telemesh/tracking/rgbd_tracker.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "telemesh/core/cpu_features.hpp"

namespace telemesh::tracking {
namespace {

using registration::KernelWeight;
using registration::Matrix6d;
using registration::Vector6d;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Pinhole of pyramid level l: pixel centres at integers, so a level-l pixel x covers level-0
// pixels 2^l x .. 2^l x + 2^l - 1 and its centre sits at 2^l (x + 0.5) - 0.5.
struct LevelCamera {
  int width = 0, height = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
};
LevelCamera ScaleCamera(const PinholeIntrinsics& K, int level) {
  const double s = 1.0 / static_cast<double>(1 << level);
  return {K.width >> level,
          K.height >> level,
          static_cast<float>(K.fx * s),
          static_cast<float>(K.fy * s),
          static_cast<float>((K.cx + 0.5) * s - 0.5),
          static_cast<float>((K.cy + 0.5) * s - 0.5)};
}

// Model intensity and its image gradient (central differences), packed so that one bilinear
// sample reads two 32-byte spans.
struct IntensityGrad {
  float i = kNaN, gx = kNaN, gy = kNaN, pad = 0;
};

struct FrameLevel {
  ImageView<const float> depth;  // level 0: the caller's image
  Image<float> depth_own;
  Image<float> intensity;  // empty without colour
  LevelCamera cam;
};

struct ModelLevel {
  ImageView<const Eigen::Vector3f> points, normals;  // level 0: the caller's images
  Image<Eigen::Vector3f> points_own, normals_own;
  Image<float> intensity;            // NaN where there is no point
  Image<IntensityGrad> intensity_g;  // empty without intensity
  LevelCamera cam;
};

// Depth of a 2x2 block: the mean of the pixels on the surface of the block's first valid pixel
// (within 3 % of its depth), so that blocks across a depth edge do not average two surfaces.
void DownsampleDepth(ImageView<const float> src, Image<float>& dst, const Parallel& pool) {
  const int w = src.width() / 2, h = src.height() / 2;
  dst.Resize(w, h);
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const float* a = src.Row(2 * y).data();
      const float* b = src.Row(2 * y + 1).data();
      float* out = dst.Row(y).data();
      for (int x = 0; x < w; ++x) {
        const float v[4] = {a[2 * x], a[2 * x + 1], b[2 * x], b[2 * x + 1]};
        float ref = 0;
        for (float d : v)
          if (d > 0) {
            ref = d;
            break;
          }
        float sum = 0;
        int n = 0;
        for (float d : v)
          if (d > 0 && std::abs(d - ref) < 0.03f * ref) {
            sum += d;
            ++n;
          }
        out[x] = n > 0 ? sum / static_cast<float>(n) : 0.0f;
      }
    }
  });
}

// Mean of each 2x2 block (NaN when any of the four is).
void DownsampleIntensity(const Image<float>& src, Image<float>& dst, const Parallel& pool) {
  const int w = src.width() / 2, h = src.height() / 2;
  dst.Resize(w, h);
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const float* a = src.Row(2 * y).data();
      const float* b = src.Row(2 * y + 1).data();
      float* out = dst.Row(y).data();
      for (int x = 0; x < w; ++x)
        out[x] = 0.25f * (a[2 * x] + a[2 * x + 1] + b[2 * x] + b[2 * x + 1]);
    }
  });
}

// Model points of a 2x2 block: the mean of those on the first valid one's surface (as
// DownsampleDepth), with the normalized mean of their normals.
void DownsampleModel(ImageView<const Eigen::Vector3f> pts, ImageView<const Eigen::Vector3f> nrm,
                     Image<Eigen::Vector3f>& pts_out, Image<Eigen::Vector3f>& nrm_out,
                     const Parallel& pool) {
  const int w = pts.width() / 2, h = pts.height() / 2;
  pts_out.Resize(w, h);
  nrm_out.Resize(w, h);
  const Eigen::Vector3f none(kNaN, kNaN, kNaN);
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < w; ++x) {
        const Eigen::Vector3f* p[4] = {&pts(2 * x, 2 * y), &pts(2 * x + 1, 2 * y),
                                       &pts(2 * x, 2 * y + 1), &pts(2 * x + 1, 2 * y + 1)};
        const Eigen::Vector3f* n[4] = {&nrm(2 * x, 2 * y), &nrm(2 * x + 1, 2 * y),
                                       &nrm(2 * x, 2 * y + 1), &nrm(2 * x + 1, 2 * y + 1)};
        float ref = 0;
        for (int k = 0; k < 4; ++k)
          if (p[k]->z() > 0 && n[k]->allFinite()) {
            ref = p[k]->z();
            break;
          }
        Eigen::Vector3f sp = Eigen::Vector3f::Zero(), sn = Eigen::Vector3f::Zero();
        int c = 0;
        for (int k = 0; k < 4; ++k)
          if (p[k]->z() > 0 && n[k]->allFinite() && std::abs(p[k]->z() - ref) < 0.03f * ref) {
            sp += *p[k];
            sn += *n[k];
            ++c;
          }
        const float len = sn.norm();
        if (c > 0 && len > 0) {
          pts_out(x, y) = sp / static_cast<float>(c);
          nrm_out(x, y) = sn / len;
        } else {
          pts_out(x, y) = none;
          nrm_out(x, y) = none;
        }
      }
    }
  });
}

void IntensityGradients(const Image<float>& in, Image<IntensityGrad>& out, const Parallel& pool) {
  const int w = in.width(), h = in.height();
  out.Resize(w, h);
  pool.For(0, h, 16, [&](std::int64_t y0, std::int64_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      IntensityGrad* o = out.Row(y).data();
      const float* c = in.Row(y).data();
      const float* up = y > 0 ? in.Row(y - 1).data() : nullptr;
      const float* dn = y + 1 < h ? in.Row(y + 1).data() : nullptr;
      for (int x = 0; x < w; ++x) {
        IntensityGrad g;
        g.i = c[x];
        g.gx = x > 0 && x + 1 < w ? 0.5f * (c[x + 1] - c[x - 1]) : kNaN;
        g.gy = up && dn ? 0.5f * (dn[x] - up[x]) : kNaN;
        o[x] = g;
      }
    }
  });
}

// The normal equations of one pass, in double across rows (each row sums in float).
struct System {
  double h[21] = {};  // upper triangle of H, row by row
  double g[6] = {};
  double sse_geo = 0, sse_photo = 0;
  std::int64_t valid = 0, pairs = 0, photo = 0;
  System& operator+=(const System& o) {
    for (int k = 0; k < 21; ++k) h[k] += o.h[k];
    for (int k = 0; k < 6; ++k) g[k] += o.g[k];
    sse_geo += o.sse_geo;
    sse_photo += o.sse_photo;
    valid += o.valid;
    pairs += o.pairs;
    photo += o.photo;
    return *this;
  }
};

struct PassSettings {
  Eigen::Matrix3f R;
  Eigen::Vector3f t;
  float max_pair_d2;
  float min_depth, max_depth;
  float sigma_geo, inv_sigma_photo, photo_weight;
  bool quadratic_noise;
  float kernel_threshold;
  registration::RobustKernel kernel;
  int stride;
  bool photometric;
};

// Eight float lanes (GCC/clang vector extensions): one AVX2 register, or two SSE2 ones in the
// baseline build. Only used inside RowBody, never across a call (the ABI differs by ISA).
using F8 = float __attribute__((vector_size(32)));

// One frame row of a pass at one level: projective pairs and the normal equations of the
// geometric (point-to-plane, KinectFusion) and photometric residuals (Steinbruecker et al. 2011:
// r = I_model(pi(T p)) - I_frame(u), J = grad I . dpi/dq . dq/dxi), added to `acc`. Each
// residual adds w [J r 0] [J r]^T to seven 8-lane columns kept in registers (H, then g), summed
// in float over the row and in double across rows. Inlined into a baseline and an AVX2 copy.
[[gnu::always_inline]] inline void RowBody(const FrameLevel& f, const ModelLevel& m,
                                           const PassSettings& s, int y, System& acc) {
  const LevelCamera& fc = f.cam;
  const LevelCamera& mc = m.cam;
  const float ifx = 1.0f / fc.fx, ify = 1.0f / fc.fy;
  const float* depth = f.depth.Row(y).data();
  const float* inten = s.photometric ? f.intensity.Row(y).data() : nullptr;
  F8 c0{}, c1{}, c2{}, c3{}, c4{}, c5{}, c6{};
  const auto add = [&](const Eigen::Vector3f& q, const Eigen::Vector3f& a, float w, float r) {
    const Eigen::Vector3f c = q.cross(a);
    const F8 J = {c.x(), c.y(), c.z(), a.x(), a.y(), a.z(), r, 0.0f};
    const F8 wJ = J * w;
    c0 += wJ * J[0];
    c1 += wJ * J[1];
    c2 += wJ * J[2];
    c3 += wJ * J[3];
    c4 += wJ * J[4];
    c5 += wJ * J[5];
    c6 += wJ * J[6];
  };
  float sse_geo = 0, sse_photo = 0;
  int valid = 0, pairs = 0, photo = 0;
  const float yn = (static_cast<float>(y) - fc.cy) * ify;
  for (int x = 0; x < fc.width; x += s.stride) {
    const float z = depth[x];
    if (!(z > s.min_depth && z < s.max_depth)) continue;
    ++valid;
    const Eigen::Vector3f p((static_cast<float>(x) - fc.cx) * ifx * z, yn * z, z);
    const Eigen::Vector3f q = s.R * p + s.t;
    if (!(q.z() > 0)) continue;
    const float iz = 1.0f / q.z();
    const float u = mc.fx * q.x() * iz + mc.cx, v = mc.fy * q.y() * iz + mc.cy;
    if (!(u > -0.5f && v > -0.5f && u < static_cast<float>(mc.width) - 0.5f &&
          v < static_cast<float>(mc.height) - 0.5f))
      continue;
    const int ui = static_cast<int>(u + 0.5f), vi = static_cast<int>(v + 0.5f);
    const Eigen::Vector3f& mp = m.points(ui, vi);
    const Eigen::Vector3f d = q - mp;
    if (!(d.squaredNorm() < s.max_pair_d2)) continue;  // false for NaN points too
    const Eigen::Vector3f& n = m.normals(ui, vi);
    const float r = n.dot(d);
    if (!(r == r)) continue;  // a model point without a normal (NaN)
    ++pairs;
    sse_geo += r * r;
    // Structured-light depth noise grows with z^2 (Khoshelham and Elberink 2012; Nguyen et al.
    // 2012): far pixels count less.
    const float sg = s.quadratic_noise ? s.sigma_geo * std::max(0.5f, z * z) : s.sigma_geo;
    const float isg = 1.0f / sg;
    add(q, n, KernelWeight(s.kernel, r * isg, s.kernel_threshold) * isg * isg, r);
    if (!inten) continue;
    // Bilinear sample of the model's intensity and gradient at (u, v); u, v > -0.5 here.
    if (!(u >= 0 && v >= 0)) continue;
    const int x0 = static_cast<int>(u), y0 = static_cast<int>(v);
    if (x0 + 1 >= mc.width || y0 + 1 >= mc.height) continue;
    const float ax = u - static_cast<float>(x0), ay = v - static_cast<float>(y0);
    const IntensityGrad* g0 = &m.intensity_g(x0, y0);
    const IntensityGrad* g1 = &m.intensity_g(x0, y0 + 1);
    const float w00 = (1 - ax) * (1 - ay), w10 = ax * (1 - ay), w01 = (1 - ax) * ay, w11 = ax * ay;
    const float im = w00 * g0[0].i + w10 * g0[1].i + w01 * g1[0].i + w11 * g1[1].i;
    const float gx = w00 * g0[0].gx + w10 * g0[1].gx + w01 * g1[0].gx + w11 * g1[1].gx;
    const float gy = w00 * g0[0].gy + w10 * g0[1].gy + w01 * g1[0].gy + w11 * g1[1].gy;
    const float ic = inten[x];
    if (!std::isfinite(im + gx + gy + ic)) continue;
    const float rc = im - ic;
    ++photo;
    sse_photo += rc * rc;
    const float gfx = gx * mc.fx * iz, gfy = gy * mc.fy * iz;
    const Eigen::Vector3f a(gfx, gfy, -(gfx * q.x() + gfy * q.y()) * iz);
    add(q, a,
        KernelWeight(s.kernel, rc * s.inv_sigma_photo, s.kernel_threshold) * s.photo_weight *
            s.inv_sigma_photo * s.inv_sigma_photo,
        rc);
  }
  const F8 cols[6] = {c0, c1, c2, c3, c4, c5};
  int k = 0;
  for (int i = 0; i < 6; ++i) {
    for (int j = i; j < 6; ++j) acc.h[k++] += cols[j][i];
    acc.g[i] += c6[i];
  }
  acc.sse_geo += sse_geo;
  acc.sse_photo += sse_photo;
  acc.valid += valid;
  acc.pairs += pairs;
  acc.photo += photo;
}

void RowBaseline(const FrameLevel& f, const ModelLevel& m, const PassSettings& s, int y,
                 System& acc) {
  RowBody(f, m, s, y, acc);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
[[gnu::target("avx2")]] void RowAvx2(const FrameLevel& f, const ModelLevel& m,
                                     const PassSettings& s, int y, System& acc) {
  RowBody(f, m, s, y, acc);
}
#endif

// One pass over the frame's pixels at one level, rows in parallel.
System Pass(const FrameLevel& f, const ModelLevel& m, const PassSettings& s, const Parallel& pool) {
  auto row = &RowBaseline;
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (CpuHasAvx2()) row = &RowAvx2;
#endif
  const int rows = (f.cam.height + s.stride - 1) / s.stride;
  return pool.Reduce(
      0, rows, 4, System{},
      [&](std::int64_t r0, std::int64_t r1, System acc) {
        for (std::int64_t rr = r0; rr < r1; ++rr)
          row(f, m, s, static_cast<int>(rr) * s.stride, acc);
        return acc;
      },
      [](System a, const System& b) { return a += b; });
}

std::string Describe(const PinholeIntrinsics& k) {
  return std::to_string(k.width) + " x " + std::to_string(k.height);
}

}  // namespace

struct RgbdTracker::Impl {
  FrameLevel frame[kPyramidLevels];
  ModelLevel model[kPyramidLevels];
  bool frame_intensity = false, model_intensity = false;
  std::vector<std::size_t> nearest;

  void PrepareFrame(const TrackingInput& in, const Parallel& pool) {
    frame[0].depth = in.depth_m;
    frame[0].cam = ScaleCamera(in.intrinsics, 0);
    frame_intensity = !in.color.empty();
    if (frame_intensity) {
      Image<float>& i0 = frame[0].intensity;
      i0.Resize(in.color.width(), in.color.height());
      pool.For(0, i0.height(), 16, [&](std::int64_t y0, std::int64_t y1) {
        for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
          const Rgb8* c = in.color.Row(y).data();
          float* o = i0.Row(y).data();
          for (int x = 0; x < i0.width(); ++x) o[x] = Intensity(c[x]);
        }
      });
    }
    for (int l = 1; l < kPyramidLevels; ++l) {
      DownsampleDepth(frame[l - 1].depth, frame[l].depth_own, pool);
      frame[l].depth = frame[l].depth_own.view();
      frame[l].cam = ScaleCamera(in.intrinsics, l);
      if (frame_intensity) DownsampleIntensity(frame[l - 1].intensity, frame[l].intensity, pool);
    }
  }

  void PrepareModel(const ModelView& mv, const Parallel& pool) {
    model[0].points = mv.points.view();
    model[0].normals = mv.normals.view();
    model[0].cam = ScaleCamera(mv.intrinsics, 0);
    model_intensity = mv.has_intensity();
    if (model_intensity) {
      // The model's intensity only where it has a point, so that no sample mixes in the
      // background.
      Image<float>& i0 = model[0].intensity;
      i0.Resize(mv.intensity.width(), mv.intensity.height());
      pool.For(0, i0.height(), 16, [&](std::int64_t y0, std::int64_t y1) {
        for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
          const float* src = mv.intensity.Row(y).data();
          const Eigen::Vector3f* p = mv.points.Row(y).data();
          float* o = i0.Row(y).data();
          for (int x = 0; x < i0.width(); ++x) o[x] = p[x].z() > 0 ? src[x] : kNaN;
        }
      });
      IntensityGradients(i0, model[0].intensity_g, pool);
    }
    for (int l = 1; l < kPyramidLevels; ++l) {
      ModelLevel& ml = model[l];
      DownsampleModel(model[l - 1].points, model[l - 1].normals, ml.points_own, ml.normals_own,
                      pool);
      ml.points = ml.points_own.view();
      ml.normals = ml.normals_own.view();
      ml.cam = ScaleCamera(mv.intrinsics, l);
      if (model_intensity) {
        DownsampleIntensity(model[l - 1].intensity, ml.intensity, pool);
        IntensityGradients(ml.intensity, ml.intensity_g, pool);
      }
    }
  }

  // Gauss–Newton coarse to fine from T_ref_cam; fills the statistics of `out` from the last
  // finest-level pass.
  Transform3d Align(const TrackingConfig& c, const std::optional<GyroPrior>& gyro,
                    Transform3d T_ref_cam, const Parallel& pool, TrackResult& out) const {
    out.iterations = 0;
    System last;
    for (int l = kPyramidLevels - 1; l >= 0; --l) {
      PassSettings s;
      s.max_pair_d2 = c.max_pair_distance_m[static_cast<std::size_t>(l)] *
                      c.max_pair_distance_m[static_cast<std::size_t>(l)];
      s.min_depth = c.min_depth_m;
      s.max_depth = c.max_depth_m;
      s.sigma_geo = c.depth_sigma_m;
      s.quadratic_noise = c.quadratic_depth_noise;
      s.inv_sigma_photo = 1.0f / c.intensity_sigma;
      s.photo_weight = c.photometric_weight;
      s.kernel = c.kernel;
      s.kernel_threshold = c.kernel_threshold;
      s.stride = l == 0 ? std::max(1, c.finest_stride) : 1;
      s.photometric = frame_intensity && model_intensity && c.photometric_weight > 0;
      const int iters = std::max(l == 0 ? 1 : 0, c.iterations[static_cast<std::size_t>(l)]);
      for (int it = 0; it < iters; ++it) {
        const Transform3f Tf = T_ref_cam.cast<float>();
        s.R = Tf.R;
        s.t = Tf.t;
        const System sys = Pass(frame[l], model[l], s, pool);
        ++out.iterations;
        if (l == 0) last = sys;
        if (sys.pairs < 6) break;
        Matrix6d H;
        Vector6d g;
        int k = 0;
        for (int i = 0; i < 6; ++i)
          for (int j = i; j < 6; ++j) H(i, j) = H(j, i) = sys.h[k++];
        for (int i = 0; i < 6; ++i) g(i) = sys.g[i];
        if (gyro && gyro->weight > 0) {
          // Rotation residual log(R R_prior^T): under R <- exp(omega) R its Jacobian is the
          // identity on omega (to first order).
          const Eigen::AngleAxisd aa(T_ref_cam.R * gyro->R_ref_cam.transpose());
          H.topLeftCorner<3, 3>() += gyro->weight * Eigen::Matrix3d::Identity();
          g.head<3>() += gyro->weight * aa.angle() * aa.axis();
        }
        const Vector6d xi = registration::SolveDegenerateAware(H, g, c.degenerate_ratio);
        if (!xi.allFinite()) break;
        T_ref_cam = registration::TwistStep(xi) * T_ref_cam;
        // Coarser levels only need to bring the pose into the next level's basin: their stop
        // thresholds double per level.
        const double level_scale = static_cast<double>(1 << l);
        if (xi.head<3>().norm() < c.stop_rotation_rad * level_scale &&
            xi.tail<3>().norm() < c.stop_translation_m * level_scale)
          break;
      }
    }
    out.inliers = static_cast<std::size_t>(last.pairs);
    out.inlier_ratio =
        last.valid > 0 ? static_cast<double>(last.pairs) / static_cast<double>(last.valid) : 0;
    out.rms_geometric_m =
        last.pairs > 0 ? std::sqrt(last.sse_geo / static_cast<double>(last.pairs)) : 0;
    out.rms_photometric =
        last.photo > 0 ? std::sqrt(last.sse_photo / static_cast<double>(last.photo)) : 0;
    return T_ref_cam;
  }
};

namespace {

// The loss checks. A frame is lost when
// - fewer than min_inliers (1000) finest-level pixels found a model pair: too little surface in
//   common to constrain six degrees of freedom reliably;
// - inliers are fewer than min_inlier_ratio (30 %) of the frame's pixels with depth: frame to
//   frame at 30 Hz the overlap is far above this (7-Scenes: > 80 %), a wrong alignment or a view
//   the model does not cover falls below;
// - the point-to-plane RMS of the inliers exceeds max_rms_geometric_m (2 cm, several times the
//   Kinect's noise at 3 m): the pairs do not describe the same surface;
// - the pose moved more than max_translation_m (0.3 m) or max_rotation_deg (30 deg) from the
//   guess: a hand-held camera does not move that much between frames, ICP that does has slid.
void Check(const TrackingConfig& c, const Transform3d& T_world_guess, TrackResult& r) {
  const auto fail = [&](TrackStatus s, std::string why) {
    r.ok = false;
    r.status = s;
    r.message = std::move(why);
  };
  r.ok = true;
  r.status = TrackStatus::kOk;
  r.message.clear();
  const double moved_m = TranslationDistance(T_world_guess, r.T_world_cam);
  const double turned_deg =
      RotationAngleRad(T_world_guess, r.T_world_cam) * 180.0 / std::numbers::pi;
  if (!r.T_world_cam.R.allFinite() || !r.T_world_cam.t.allFinite()) {
    fail(TrackStatus::kImplausibleMotion, "the pose is not finite");
  } else if (r.inliers < c.min_inliers) {
    fail(TrackStatus::kTooFewPoints, "lost: " + std::to_string(r.inliers) +
                                         " pixels paired with the model, fewer than " +
                                         std::to_string(c.min_inliers));
  } else if (r.inlier_ratio < c.min_inlier_ratio) {
    fail(TrackStatus::kLowInlierRatio, "lost: inlier ratio " + std::to_string(r.inlier_ratio) +
                                           " below " + std::to_string(c.min_inlier_ratio));
  } else if (r.rms_geometric_m > c.max_rms_geometric_m) {
    fail(TrackStatus::kHighResidual, "lost: point-to-plane RMS " +
                                         std::to_string(r.rms_geometric_m) + " m above " +
                                         std::to_string(c.max_rms_geometric_m) + " m");
  } else if (moved_m > c.max_translation_m || turned_deg > c.max_rotation_deg) {
    fail(TrackStatus::kImplausibleMotion,
         "lost: moved " + std::to_string(moved_m) + " m and " + std::to_string(turned_deg) +
             " deg from the guess (limits " + std::to_string(c.max_translation_m) + " m, " +
             std::to_string(c.max_rotation_deg) + " deg)");
  }
}

// The nearest rotation (SVD projection onto SO(3)). Poses from files carry rotations that are
// orthonormal only to ~1e-4 (7-Scenes); composing T_ref^-1 (which uses R^T) with them would feed
// that error back into every frame-to-frame estimate and grow it threefold per frame.
Transform3d Orthonormalized(const Transform3d& T) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(T.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) = -U.col(2);
    R = U * svd.matrixV().transpose();
  }
  return Transform3d::FromRt(R, T.t);
}

std::string CheckInput(const TrackingInput& f, const ModelView& m) {
  if (Status s = f.intrinsics.Validate(); !s) return "frame intrinsics: " + s.error().message;
  if (f.depth_m.width() != f.intrinsics.width || f.depth_m.height() != f.intrinsics.height)
    return "frame depth is " + std::to_string(f.depth_m.width()) + " x " +
           std::to_string(f.depth_m.height()) + ", its intrinsics say " + Describe(f.intrinsics);
  if (!f.color.empty() &&
      (f.color.width() != f.depth_m.width() || f.color.height() != f.depth_m.height()))
    return "frame colour is " + std::to_string(f.color.width()) + " x " +
           std::to_string(f.color.height()) + ", not registered to the " +
           std::to_string(f.depth_m.width()) + " x " + std::to_string(f.depth_m.height()) +
           " depth";
  if (Status s = m.intrinsics.Validate(); !s) return "model intrinsics: " + s.error().message;
  const auto fits = [&](int w, int h) {
    return w == m.intrinsics.width && h == m.intrinsics.height;
  };
  if (!fits(m.points.width(), m.points.height()) || !fits(m.normals.width(), m.normals.height()))
    return "model points/normals are " + std::to_string(m.points.width()) + " x " +
           std::to_string(m.points.height()) + " / " + std::to_string(m.normals.width()) + " x " +
           std::to_string(m.normals.height()) + ", its intrinsics say " + Describe(m.intrinsics);
  if (m.has_intensity() && !fits(m.intensity.width(), m.intensity.height()))
    return "model intensity is " + std::to_string(m.intensity.width()) + " x " +
           std::to_string(m.intensity.height()) + ", its intrinsics say " + Describe(m.intrinsics);
  if ((f.intrinsics.width >> (kPyramidLevels - 1)) < 8 ||
      (f.intrinsics.height >> (kPyramidLevels - 1)) < 8 ||
      (m.intrinsics.width >> (kPyramidLevels - 1)) < 8 ||
      (m.intrinsics.height >> (kPyramidLevels - 1)) < 8)
    return "images smaller than 32 x 32 pixels cannot be tracked over " +
           std::to_string(kPyramidLevels) + " pyramid levels";
  return {};
}

}  // namespace

RgbdTracker::RgbdTracker(const TrackingConfig& config, const Parallel& pool)
    : config_(config), pool_(&pool), impl_(std::make_unique<Impl>()) {}
RgbdTracker::~RgbdTracker() = default;
RgbdTracker::RgbdTracker(RgbdTracker&&) noexcept = default;
RgbdTracker& RgbdTracker::operator=(RgbdTracker&&) noexcept = default;

TrackResult RgbdTracker::Track(const TrackingInput& frame, const ModelView& model,
                               const Transform3d& T_world_guess) {
  TrackResult r;
  r.T_world_cam = T_world_guess;
  if (std::string why = CheckInput(frame, model); !why.empty()) {
    r.status = TrackStatus::kBadInput;
    r.message = std::move(why);
    return r;
  }
  impl_->PrepareFrame(frame, *pool_);
  impl_->PrepareModel(model, *pool_);
  const Transform3d T_world_ref = Orthonormalized(model.T_world_ref);
  const Transform3d T_ref_cam = impl_->Align(
      config_, frame.gyro, T_world_ref.Inverse() * Orthonormalized(T_world_guess), *pool_, r);
  r.T_world_cam = T_world_ref * T_ref_cam;
  Check(config_, T_world_guess, r);
  return r;
}

TrackResult RgbdTracker::Relocalise(const TrackingInput& frame, const KeyframeStore& keyframes,
                                    const Transform3d& T_world_last) {
  TrackResult best;
  best.T_world_cam = T_world_last;
  best.status = TrackStatus::kTooFewPoints;
  best.message = "no keyframes to relocalise against";
  if (keyframes.size() == 0) return best;
  if (std::string why = CheckInput(frame, keyframes[0]); !why.empty()) {
    best.status = TrackStatus::kBadInput;
    best.message = std::move(why);
    return best;
  }
  keyframes.Nearest(T_world_last, static_cast<std::size_t>(std::max(0, config_.relocalise_tries)),
                    impl_->nearest);
  impl_->PrepareFrame(frame, *pool_);
  bool have = false;
  for (std::size_t slot : impl_->nearest) {
    const ModelView& kf = keyframes[slot];
    if (!CheckInput(frame, kf).empty()) continue;
    impl_->PrepareModel(kf, *pool_);
    TrackResult r;
    // The gyro prior is relative to the model the caller tracked against, not to a keyframe.
    const Transform3d T_ref_cam =
        impl_->Align(config_, std::nullopt, Transform3d::Identity(), *pool_, r);
    r.T_world_cam = Orthonormalized(kf.T_world_ref) * T_ref_cam;
    r.keyframe = static_cast<int>(slot);
    Check(config_, kf.T_world_ref, r);
    const bool better =
        !have || (r.ok && !best.ok) || (r.ok == best.ok && r.inlier_ratio > best.inlier_ratio);
    if (better) {
      best = std::move(r);
      have = true;
    }
  }
  return best;
}

}  // namespace telemesh::tracking
