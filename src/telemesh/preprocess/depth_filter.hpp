// Depth clean-up before fusion: range gate, hole filling (seed 000 eq. 1), bilateral and
// colour-guided joint bilateral smoothing, flying-pixel removal, a 3-frame temporal median. Every
// filter works on raw 16-bit depth in place (0 = no measurement), reuses the scratch it is given,
// and the spatial ones run in parallel over rows.
#pragma once

#include <array>
#include <cstdint>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"

namespace telemesh::preprocess {

struct FlyingPixelConfig {
  float relative_jump =
      0.03f;  // a neighbour this much nearer or farther (as a fraction of depth) is an edge
  float min_jump_m = 0.02f;  // never call a jump below this an edge (sensor noise)
};

// Removes pixels at depth discontinuities (set to 0), where time-of-flight and stereo sensors
// report "flying" depths between the foreground and the background (Lindner et al. 2010). A pixel
// flies when it jumps from both of its neighbours along one of the four lines through it
// (horizontal, vertical, two diagonals): a mixed depth between two surfaces. A silhouette pixel
// continues its own surface on one side, so it stays — removing every pixel with one far
// neighbour erased the grazing sides of a person, the surface a front/back rig sees least of.
// `scratch` is reused between calls. Returns the number of pixels removed.
std::int64_t RemoveFlyingPixels(DepthImage& depth, const FlyingPixelConfig& config,
                                Image<std::uint16_t>& scratch, const Parallel& pool);

// Zeroes pixels nearer than min_m or farther than max_m (max_m <= 0: no far limit). Returns how
// many.
std::int64_t GateDepth(DepthImage& depth, float min_m, float max_m);

// A rectangle of pixels, [x0, x1) x [y0, y1).
struct PixelBox {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  std::int64_t area() const { return empty() ? 0 : std::int64_t{x1 - x0} * std::int64_t{y1 - y0}; }
};

// The raw depth range [lo, hi] that GateDepth(depth, min_m, max_m) keeps (lo >= 1).
struct RawRange {
  std::uint16_t lo = 1, hi = 0xFFFF;
};
RawRange GateRange(float units_per_m, float min_m, float max_m);

// The bounding box of the mask's non-zero pixels, or of the pixels whose raw depth lies in
// `range`; an empty box when there are none.
PixelBox NonZeroBox(const MaskImage& mask);
PixelBox DepthRangeBox(const DepthImage& depth, RawRange range);

// GateDepth and then RemoveFlyingPixels (`flying` == nullptr: the gate alone) in one pass from
// `in` into `out`, only inside `box` (clipped to the image): `out` is 0 outside it. Inside the box
// `out` is bit for bit what the two steps give on the whole image: neighbours just outside the box
// are read from `in`. So a caller that uses only the pixels of a foreground (a mask, a z_max gate)
// cleans just that foreground's box, with no copy of the whole image. `in` and `out` may be the
// same image. Returns the flying pixels removed (in the box).
std::int64_t GateAndRemoveFlyingPixels(const DepthImage& in, float min_m, float max_m,
                                       const FlyingPixelConfig* flying, PixelBox box,
                                       DepthImage& out, Image<std::uint16_t>& scratch,
                                       const Parallel& pool);

struct HoleFillConfig {
  int radius = 2;         // window (2 r + 1)^2 around each hole pixel
  int min_valid = 4;      // m of eq. 1: fill only when at least this many neighbours are valid
  float sigma_px = 1.5f;  // Gaussian spatial weight w(x_l, y_l)
  // Improvement on eq. 1: average only the neighbours within this distance of the nearest one, so a
  // hole on a silhouette takes the foreground's depth instead of a flying mix of both surfaces.
  // 0 = the published, unguarded average.
  float max_spread_m = 0.03f;
};

// Seed 000 eq. 1: D(p) = (1 / w_n) sum_l w(x_l, y_l) D_l over the valid neighbours of each hole
// pixel; one pass over the original image (larger holes stay). Returns the pixels filled.
std::int64_t FillHoles(DepthImage& depth, const HoleFillConfig& config,
                       Image<std::uint16_t>& scratch, const Parallel& pool);

struct BilateralConfig {
  int radius = 3;
  float sigma_px = 2.0f;
  // Range kernel: sigma grows with depth like sensor noise, sigma_m(z) = sigma_depth_m * z^2 (m),
  // so near and far surfaces are smoothed alike relative to their noise.
  float sigma_depth_m = 0.01f;
  float sigma_color = 12.0f;  // joint bilateral: colour distance scale (0-255 per channel)
};

// Bilateral filter (Tomasi & Manduchi 1998) on valid pixels; holes stay holes and do not vote.
void BilateralFilter(DepthImage& depth, const BilateralConfig& config,
                     Image<std::uint16_t>& scratch, const Parallel& pool);

// Joint (cross) bilateral filter guided by a colour image registered to the depth image (same
// size): edges in colour stop the smoothing as well as depth edges do (Kopf et al. 2007). An
// error names both sizes when they differ.
Status JointBilateralFilter(DepthImage& depth, const ColorImage& guide,
                            const BilateralConfig& config, Image<std::uint16_t>& scratch,
                            const Parallel& pool);

// Per-pixel median of the last three frames (temporal noise and single-frame dropouts). A pixel
// valid in fewer than two of the three stays as the newest frame has it; the first two frames pass
// through. Frames must keep their size; a new size restarts the history.
class TemporalMedian {
 public:
  void Apply(DepthImage& depth);
  void Reset() { frames_seen_ = 0; }

 private:
  std::array<Image<std::uint16_t>, 2> history_;  // the two previous frames, unfiltered
  int frames_seen_ = 0;
  int oldest_ = 0;
};

}  // namespace telemesh::preprocess
