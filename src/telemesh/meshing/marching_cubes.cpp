#include "telemesh/meshing/marching_cubes.hpp"

#include "telemesh/meshing/internal/block_meshes.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <Eigen/Geometry>

namespace telemesh::meshing {
namespace {

using fusion::BlockIndex;
using fusion::kBlockSide;

Eigen::Vector3i CornerOffset(int c) { return {c & 1, (c >> 1) & 1, (c >> 2) & 1}; }

int EdgeId(int a, int b) {
  const int diff = a ^ b;
  const int axis = diff == 1 ? 0 : diff == 2 ? 1 : 2;
  const int lo = std::min(a, b);
  // The k-th corner (in increasing order) whose bit `axis` is 0.
  int k = 0;
  for (int c = 0; c < lo; ++c) k += ((c >> axis) & 1) == 0 ? 1 : 0;
  return axis * 4 + k;
}

// The cube's six faces, each with its corners in counter-clockwise order seen from outside; face
// 2 * axis + side is the one at offset `side` along `axis`.
using McFaceList = std::array<std::array<int, 4>, 6>;
McFaceList BuildFaces() {
  McFaceList faces{};
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      std::vector<int> cs;
      for (int c = 0; c < 8; ++c)
        if (((c >> axis) & 1) == side) cs.push_back(c);
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      n[axis] = side ? 1.0 : -1.0;
      const Eigen::Vector3d u = Eigen::Vector3d::Unit((axis + 1) % 3), v = n.cross(u);
      const Eigen::Vector3d center = Eigen::Vector3d::Constant(0.5) + 0.5 * n;
      std::sort(cs.begin(), cs.end(), [&](int a, int b) {
        const Eigen::Vector3d pa = CornerOffset(a).cast<double>() - center;
        const Eigen::Vector3d pb = CornerOffset(b).cast<double>() - center;
        return std::atan2(pa.dot(v), pa.dot(u)) < std::atan2(pb.dot(v), pb.dot(u));
      });
      faces[static_cast<std::size_t>(2 * axis + side)] = {cs[0], cs[1], cs[2], cs[3]};
    }
  }
  return faces;
}

const McFaceList& Faces() {
  static const McFaceList faces = BuildFaces();
  return faces;
}

// Bit f set when face f is ambiguous under `mask`: its inside corners are diagonal.
std::uint8_t AmbiguousFaces(int mask) {
  std::uint8_t bits = 0;
  for (std::size_t f = 0; f < 6; ++f) {
    const auto& c = Faces()[f];
    const bool a = ((mask >> c[0]) & 1) != 0, b = ((mask >> c[1]) & 1) != 0;
    const bool cc = ((mask >> c[2]) & 1) != 0, d = ((mask >> c[3]) & 1) != 0;
    if (a == cc && b == d && a != b) bits = static_cast<std::uint8_t>(bits | (1u << f));
  }
  return bits;
}

// One case: on each face, walking its corners counter-clockwise seen from outside, pair every
// outside-to-inside crossing with an inside-to-outside crossing — the next one, which cuts the
// inside corners off each other, or, on an ambiguous face whose bit is set in `joined`, the
// previous one, which joins the two inside corners by a band across the face. The directed
// segments chain into closed loops; each loop is fanned into triangles. Both cubes sharing a face
// make the same choice for it, so the surface has no cracks.
McCase BuildCase(int mask, std::uint8_t joined) {
  auto inside = [&](int c) { return ((mask >> c) & 1) != 0; };
  std::array<int, 12> next;
  next.fill(-1);
  for (std::size_t fi = 0; fi < 6; ++fi) {
    const auto& f = Faces()[fi];
    const bool join = ((joined >> fi) & 1) != 0;
    std::array<int, 4> type{};  // 0 none, 1 out->in, 2 in->out, for the edge from corner k to k+1
    for (int k = 0; k < 4; ++k) {
      const bool a = inside(f[static_cast<std::size_t>(k)]);
      const bool b = inside(f[static_cast<std::size_t>((k + 1) % 4)]);
      type[static_cast<std::size_t>(k)] = a == b ? 0 : (b ? 1 : 2);
    }
    for (int k = 0; k < 4; ++k) {
      if (type[static_cast<std::size_t>(k)] != 1) continue;
      for (int j = 1; j < 4; ++j) {
        const int m = join ? (k + 4 - j) % 4 : (k + j) % 4;
        if (type[static_cast<std::size_t>(m)] == 2) {
          next[static_cast<std::size_t>(
              EdgeId(f[static_cast<std::size_t>(k)], f[static_cast<std::size_t>((k + 1) % 4)]))] =
              EdgeId(f[static_cast<std::size_t>(m)], f[static_cast<std::size_t>((m + 1) % 4)]);
          break;
        }
      }
    }
  }
  McCase out;
  out.fill(-1);
  std::size_t n = 0;
  std::array<bool, 12> used{};
  for (int start = 0; start < 12; ++start) {
    if (next[static_cast<std::size_t>(start)] < 0 || used[static_cast<std::size_t>(start)])
      continue;
    std::array<int, 12> loop{};
    std::size_t len = 0;
    for (int e = start; !used[static_cast<std::size_t>(e)]; e = next[static_cast<std::size_t>(e)]) {
      used[static_cast<std::size_t>(e)] = true;
      loop[len++] = e;
    }
    for (std::size_t i = 1; i + 1 < len; ++i) {
      out[n++] = static_cast<std::int8_t>(loop[0]);
      out[n++] = static_cast<std::int8_t>(loop[i]);
      out[n++] = static_cast<std::int8_t>(loop[i + 1]);
    }
  }
  return out;
}

// Every (mask, joined faces) case, indexed mask * 64 + joined, oriented so that for corner 0 alone
// inside the normal points away from corner 0. (Eigen expressions must not escape the lambda: they
// would refer to its temporaries.)
std::vector<McCase> BuildTable() {
  std::vector<McCase> table(256 * 64);
  for (int mask = 0; mask < 256; ++mask) {
    const std::uint8_t amb = AmbiguousFaces(mask);
    for (int joined = 0; joined < 64; ++joined) {
      // Bits of faces that are not ambiguous change nothing; build each distinct case once.
      const auto j = static_cast<std::uint8_t>(joined & amb);
      table[static_cast<std::size_t>(mask * 64 + joined)] =
          j == joined ? BuildCase(mask, j) : table[static_cast<std::size_t>(mask * 64 + j)];
    }
  }
  auto mid = [](int e) -> Eigen::Vector3d {
    const auto c = McEdgeCorners(e);
    return 0.5 * (CornerOffset(c[0]) + CornerOffset(c[1])).cast<double>();
  };
  const McCase& one = table[64];
  const Eigen::Vector3d a = mid(one[0]), b = mid(one[1]), c = mid(one[2]);
  if ((b - a).cross(c - a).dot(Eigen::Vector3d::Ones()) < 0) {
    for (McCase& t : table)
      for (std::size_t i = 0; i + 2 < 37 && t[i] >= 0; i += 3) std::swap(t[i + 1], t[i + 2]);
  }
  return table;
}

const std::vector<McCase>& FullTable() {
  static const std::vector<McCase> table = BuildTable();
  return table;
}

std::array<std::uint8_t, 256> BuildAmbiguity() {
  std::array<std::uint8_t, 256> a{};
  for (int m = 0; m < 256; ++m) a[static_cast<std::size_t>(m)] = AmbiguousFaces(m);
  return a;
}

// The faces (of those ambiguous under `mask`) on which the bilinear interpolant of the four corner
// values joins the inside corners: its saddle value (f0 f2 - f1 f3) / (f0 + f2 - f1 - f3), corners
// in cyclic order, is inside (negative). This is Nielson and Hamann's asymptotic decider.
std::uint8_t JoinedFaces(std::uint8_t ambiguous, const float* value) {
  std::uint8_t joined = 0;
  for (std::size_t f = 0; f < 6; ++f) {
    if (((ambiguous >> f) & 1) == 0) continue;
    const auto& c = Faces()[f];
    const float f0 = value[c[0]], f1 = value[c[1]], f2 = value[c[2]], f3 = value[c[3]];
    const float den = f0 + f2 - f1 - f3;
    // den is never 0 here: the diagonal pairs have opposite signs.
    if ((f0 * f2 - f1 * f3) / den < 0) joined = static_cast<std::uint8_t>(joined | (1u << f));
  }
  return joined;
}

}  // namespace

std::array<int, 2> McEdgeCorners(int e) {
  const int axis = e / 4, k = e % 4;
  int found = 0;
  for (int c = 0; c < 8; ++c) {
    if (((c >> axis) & 1) != 0) continue;
    if (found++ == k) return {c, c | (1 << axis)};
  }
  return {0, 0};
}

const std::array<McCase, 256>& MarchingCubesTable() {
  static const std::array<McCase, 256> table = [] {
    std::array<McCase, 256> t{};
    for (std::size_t m = 0; m < 256; ++m) t[m] = FullTable()[m * 64];
    return t;
  }();
  return table;
}

const McCase& MarchingCubesCase(int mask, std::uint8_t joined_faces) {
  return FullTable()[static_cast<std::size_t>(mask * 64 + (joined_faces & 63))];
}

// Per block, reused between calls: the corner values of its 9^3 voxels (its own and the first
// layer of its +x/+y/+z neighbours), the vertex on each edge its voxels own, the cubes that make
// triangles, and the slots of the neighbours that own the other edges.
struct ExtractScratch::Block {
  std::array<float, 729> value;
  // Per cache row (y, z), row y + 9 z: bit x set when corner (x, y, z) is observed / inside.
  std::array<std::uint16_t, 81> observed_bits, inside_bits;
  // Per axis and own row (y, z), row y + 8 z: bit x set when edge_vertex of (x, y, z, axis) holds
  // a vertex (the rest of edge_vertex is stale, so it is never cleared).
  std::array<std::array<std::uint8_t, fusion::kBlockSide * fusion::kBlockSide>, 3> edge_bits;
  std::array<std::int32_t, fusion::kBlockVoxels * 3> edge_vertex;  // local vertex id (edge_bits)
  std::array<std::int32_t, 8> owner;  // slot in the list of the block at +(c & 1, c >> 1 & 1, ...)
  // The cubes with a surface: voxel index (bits 0-15), corner mask (16-23), joined faces (24-29).
  std::vector<std::uint32_t> active;
  std::vector<Eigen::Vector3f> positions;
  std::vector<Rgb8> colors;
  std::vector<Triangle> triangles;
  std::uint32_t offset = 0;
  bool has_vertices = false;  // false: edge_vertex is stale, every entry reads as -1
};

ExtractScratch::ExtractScratch() = default;
ExtractScratch::~ExtractScratch() = default;
ExtractScratch::ExtractScratch(ExtractScratch&&) noexcept = default;
ExtractScratch& ExtractScratch::operator=(ExtractScratch&&) noexcept = default;

namespace {

constexpr int S = kBlockSide;
constexpr int C = kBlockSide + 1;  // corner cache side
constexpr std::size_t Ci(int x, int y, int z) {
  return static_cast<std::size_t>((z * C + y) * C + x);
}

// Cube edge e as the offset of its lower corner and its axis (McEdgeCorners, without the loop).
struct EdgeStep {
  std::int8_t dx, dy, dz, axis;
};
const std::array<EdgeStep, 12>& EdgeSteps() {
  static const std::array<EdgeStep, 12> steps = [] {
    std::array<EdgeStep, 12> s{};
    for (int e = 0; e < 12; ++e) {
      const int c = McEdgeCorners(e)[0];
      s[static_cast<std::size_t>(e)] = {
          static_cast<std::int8_t>(c & 1), static_cast<std::int8_t>((c >> 1) & 1),
          static_cast<std::int8_t>((c >> 2) & 1), static_cast<std::int8_t>(e / 4)};
    }
    return s;
  }();
  return steps;
}

// Cube edge e's entry in edge_vertex relative to the entry (axis 0) of the cube's own voxel, when
// the whole cube is inside one block.
const std::array<std::int32_t, 12>& LocalEdgeSteps() {
  static const std::array<std::int32_t, 12> steps = [] {
    std::array<std::int32_t, 12> s{};
    for (std::size_t e = 0; e < 12; ++e) {
      const EdgeStep& st = EdgeSteps()[e];
      s[e] = ((st.dz * S + st.dy) * S + st.dx) * 3 + st.axis;
    }
    return s;
  }();
  return steps;
}

// Where cube edge e's vertex lives for a cube on the block's +x/+y/+z faces: class c has bit a
// set when the cube's coordinate along axis a is kBlockSide - 1. The vertex is in the block at
// neighbour `nb` (ExtractScratch::Block::owner), on the edge along `axis` from voxel v + delta
// there for the cube at voxel v.
struct EdgeHome {
  std::int32_t delta;
  std::uint8_t nb, axis;
};
const std::array<std::array<EdgeHome, 12>, 8>& EdgeHomes() {
  static const std::array<std::array<EdgeHome, 12>, 8> homes = [] {
    std::array<std::array<EdgeHome, 12>, 8> h{};
    for (int c = 0; c < 8; ++c) {
      for (std::size_t e = 0; e < 12; ++e) {
        const EdgeStep& st = EdgeSteps()[e];
        const int bx = st.dx & c & 1, by = st.dy & (c >> 1) & 1, bz = st.dz & (c >> 2) & 1;
        h[static_cast<std::size_t>(c)][e] = {
            (st.dz * S + st.dy) * S + st.dx - S * (bx + S * by + S * S * bz),
            static_cast<std::uint8_t>(bx | (by << 1) | (bz << 2)),
            static_cast<std::uint8_t>(st.axis)};
      }
    }
    return h;
  }();
  return homes;
}

// How far (in voxels) a vertex is kept from either end of its edge. Where the surface passes
// through a voxel centre (tsdf exactly 0 there, or so small that f0 / (f0 - f1) rounds the
// position onto the centre), every crossed edge of that corner would put its vertex on the
// corner itself: the cube's triangle between those edges has three distinct vertices at one
// point, zero area and no normal (other tools reject such meshes). With every vertex strictly
// inside its edge, no three vertices of a cube are collinear (a line meets the boundary of a
// convex cube at most twice unless it runs along a face, where it meets two edges' interiors at
// most), so every triangle has area, at least about kEdgeMargin^2 / 2 voxel^2; the case, hence the
// topology and closedness, is unchanged, and a vertex moves at most kEdgeMargin voxels (0.1 mm at
// 1 cm). Positions stay distinct from the corner in float while a coordinate is below about
// kEdgeMargin voxel * 2^23 (800 m at 1 cm).
constexpr float kEdgeMargin = 0.01f;

// Offsets in the corner cache of the 8 corners of the cube at the cache origin.
constexpr std::array<std::size_t, 8> kCornerOffset = {Ci(0, 0, 0), Ci(1, 0, 0), Ci(0, 1, 0),
                                                      Ci(1, 1, 0), Ci(0, 0, 1), Ci(1, 0, 1),
                                                      Ci(0, 1, 1), Ci(1, 1, 1)};

// Per row y of layer z of a block, bit x set: the edges from voxel (x, y, z) along +x, +y, +z with
// both ends observed and a sign change, and the cubes with all 8 corners observed, some inside
// and some not.
struct RowMasks {
  std::array<std::uint16_t, kBlockSide> ex, ey, ez, active;
};

// The masks of layer z from the bit rows (row y + 9 z), all eight rows at once; bit y of the
// result set when row y has any.
unsigned LayerMasks(const std::uint16_t* ok, const std::uint16_t* in, int z, RowMasks& m) {
  const auto r0 = static_cast<std::size_t>(z * C), r1 = static_cast<std::size_t>((z + 1) * C);
#if defined(__SSE2__)
  const auto load = [](const std::uint16_t* p) {
    return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
  };
  const __m128i ok00 = load(ok + r0), ok10 = load(ok + r0 + 1), ok01 = load(ok + r1),
                ok11 = load(ok + r1 + 1);
  const __m128i in00 = load(in + r0), in10 = load(in + r0 + 1), in01 = load(in + r1),
                in11 = load(in + r1 + 1);
  const __m128i low = _mm_set1_epi16(0xFF);
  const __m128i ok_lo = _mm_and_si128(ok00, low);
  const __m128i ex = _mm_and_si128(_mm_and_si128(ok_lo, _mm_srli_epi16(ok00, 1)),
                                   _mm_xor_si128(in00, _mm_srli_epi16(in00, 1)));
  const __m128i ey = _mm_and_si128(_mm_and_si128(ok_lo, ok10), _mm_xor_si128(in00, in10));
  const __m128i ez = _mm_and_si128(_mm_and_si128(ok_lo, ok01), _mm_xor_si128(in00, in01));
  const __m128i all_ok = _mm_and_si128(_mm_and_si128(ok00, ok10), _mm_and_si128(ok01, ok11));
  const __m128i any_in = _mm_or_si128(_mm_or_si128(in00, in10), _mm_or_si128(in01, in11));
  const __m128i all_in = _mm_and_si128(_mm_and_si128(in00, in10), _mm_and_si128(in01, in11));
  const __m128i active = _mm_andnot_si128(
      _mm_and_si128(all_in, _mm_srli_epi16(all_in, 1)),
      _mm_and_si128(_mm_and_si128(_mm_and_si128(all_ok, low), _mm_srli_epi16(all_ok, 1)),
                    _mm_or_si128(any_in, _mm_srli_epi16(any_in, 1))));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(m.ex.data()), ex);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(m.ey.data()), ey);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(m.ez.data()), ez);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(m.active.data()), active);
  const __m128i any = _mm_or_si128(_mm_or_si128(ex, ey), _mm_or_si128(ez, active));
  // One bit per row: pack the 16-bit lanes' "non-empty" flags to bytes, then take their signs.
  const __m128i full =
      _mm_andnot_si128(_mm_cmpeq_epi16(any, _mm_setzero_si128()), _mm_set1_epi16(-1));
  return static_cast<unsigned>(_mm_movemask_epi8(_mm_packs_epi16(full, _mm_setzero_si128())));
#else
  unsigned rows = 0;
  for (std::size_t y = 0; y < static_cast<std::size_t>(kBlockSide); ++y) {
    const unsigned ok00 = ok[r0 + y], ok10 = ok[r0 + y + 1], ok01 = ok[r1 + y],
                   ok11 = ok[r1 + y + 1];
    const unsigned in00 = in[r0 + y], in10 = in[r0 + y + 1], in01 = in[r1 + y],
                   in11 = in[r1 + y + 1];
    const unsigned all_ok = ok00 & ok10 & ok01 & ok11, any_in = in00 | in10 | in01 | in11,
                   all_in = in00 & in10 & in01 & in11;
    m.ex[y] = static_cast<std::uint16_t>(ok00 & (ok00 >> 1) & (in00 ^ (in00 >> 1)) & 0xFFu);
    m.ey[y] = static_cast<std::uint16_t>(ok00 & ok10 & (in00 ^ in10) & 0xFFu);
    m.ez[y] = static_cast<std::uint16_t>(ok00 & ok01 & (in00 ^ in01) & 0xFFu);
    m.active[y] = static_cast<std::uint16_t>(all_ok & (all_ok >> 1) & (any_in | (any_in >> 1)) &
                                             ~(all_in & (all_in >> 1)) & 0xFFu);
    if ((m.ex[y] | m.ey[y] | m.ez[y] | m.active[y]) != 0) rows |= 1u << y;
  }
  return rows;
#endif
}

// Pass 1 for one block whose corner cache (value and the bit rows) is filled and has both signs:
// the vertices on the edges the block owns, and the cubes that make triangles. Crossed edges and
// active cubes come eight at a time from the bit rows, so the cost follows the surface, not the
// block's volume. color(x, y, z, axis, t) gives the colour of the vertex at t along the edge from
// voxel (x, y, z); it is called only with colours on.
template <typename ColorOf>
void BlockSurface(ExtractScratch::Block& bv, BlockIndex bi, float voxel_m, bool decide, bool colors,
                  ColorOf&& color) {
  static const std::array<std::uint8_t, 256> ambiguity = BuildAmbiguity();
  const float x0 = static_cast<float>(bi.x * S) * voxel_m;
  const float y0 = static_cast<float>(bi.y * S) * voxel_m;
  const float z0 = static_cast<float>(bi.z * S) * voxel_m;
  const auto& ok = bv.observed_bits;
  const auto& in = bv.inside_bits;
  const auto row = [](int y, int z) { return static_cast<std::size_t>(z * C + y); };
  for (int z = 0; z < S; ++z) {
    RowMasks masks;
    const unsigned layer_rows = LayerMasks(ok.data(), in.data(), z, masks);
    const auto layer = static_cast<std::size_t>(z * S);
#if defined(__SSE2__)
    const auto put = [&](std::size_t axis, const std::array<std::uint16_t, kBlockSide>& m) {
      const __m128i bits = _mm_loadu_si128(reinterpret_cast<const __m128i*>(m.data()));
      _mm_storel_epi64(reinterpret_cast<__m128i*>(bv.edge_bits[axis].data() + layer),
                       _mm_packus_epi16(bits, _mm_setzero_si128()));
    };
    put(0, masks.ex);
    put(1, masks.ey);
    put(2, masks.ez);
#else
    for (std::size_t y = 0; y < static_cast<std::size_t>(S); ++y) {
      bv.edge_bits[0][layer + y] = static_cast<std::uint8_t>(masks.ex[y]);
      bv.edge_bits[1][layer + y] = static_cast<std::uint8_t>(masks.ey[y]);
      bv.edge_bits[2][layer + y] = static_cast<std::uint8_t>(masks.ez[y]);
    }
#endif
    for (unsigned rows = layer_rows; rows != 0; rows &= rows - 1) {
      const int y = std::countr_zero(rows);
      const auto ys = static_cast<std::size_t>(y);
      const unsigned in00 = in[row(y, z)], in10 = in[row(y + 1, z)], in01 = in[row(y, z + 1)],
                     in11 = in[row(y + 1, z + 1)];
      const unsigned ex = masks.ex[ys], ey = masks.ey[ys], ez = masks.ez[ys];
      const unsigned active = masks.active[ys];
      const std::array<unsigned, 3> crossed = {ex, ey, ez};
      for (unsigned bits = ex | ey | ez; bits != 0; bits &= bits - 1) {
        const int x = std::countr_zero(bits);
        const std::size_t k0 = Ci(x, y, z);
        const float f0 = bv.value[k0];
        constexpr std::array<std::size_t, 3> kAxisStep = {1, C, C * C};
        for (int axis = 0; axis < 3; ++axis) {
          if (((crossed[static_cast<std::size_t>(axis)] >> x) & 1u) == 0) continue;
          const float f1 = bv.value[k0 + kAxisStep[static_cast<std::size_t>(axis)]];
          // Linear interpolation of the zero crossing between the two voxel centres, kept
          // kEdgeMargin off both ends (see there).
          const float t = std::clamp(f0 / (f0 - f1), kEdgeMargin, 1.0f - kEdgeMargin);
          Eigen::Vector3f p(x0 + static_cast<float>(x) * voxel_m,
                            y0 + static_cast<float>(y) * voxel_m,
                            z0 + static_cast<float>(z) * voxel_m);
          p[axis] += t * voxel_m;
          bv.edge_vertex[static_cast<std::size_t>(((z * S + y) * S + x) * 3 + axis)] =
              static_cast<std::int32_t>(bv.positions.size());
          bv.positions.push_back(p);
          if (colors) bv.colors.push_back(color(x, y, z, axis, t));
        }
      }
      for (unsigned bits = active; bits != 0; bits &= bits - 1) {
        const int x = std::countr_zero(bits);
        // Corner c = dx + 2 dy + 4 dz: two bits (dx = 0, 1) from each of the four rows.
        const int mask = static_cast<int>(((in00 >> x) & 3u) | (((in10 >> x) & 3u) << 2) |
                                          (((in01 >> x) & 3u) << 4) | (((in11 >> x) & 3u) << 6));
        const std::uint8_t amb = ambiguity[static_cast<std::size_t>(mask)];
        std::uint8_t joined = 0;
        if (amb != 0 && decide) {
          const std::size_t k0 = Ci(x, y, z);
          float value[8];
          for (int c = 0; c < 8; ++c)
            value[c] = bv.value[k0 + kCornerOffset[static_cast<std::size_t>(c)]];
          joined = JoinedFaces(amb, value);
        }
        bv.active.push_back(static_cast<std::uint32_t>((z * S + y) * S + x) |
                            (static_cast<std::uint32_t>(mask) << 16) |
                            (static_cast<std::uint32_t>(joined) << 24));
      }
    }
  }
}

// Bits x of the nine values v[x]: observed (v <= observed_max) and inside (v < 0; negative values
// are observed).
void RowBits(const float* v, float observed_max, unsigned& ok, unsigned& in) {
#if defined(__SSE2__)
  const __m128 lo = _mm_loadu_ps(v), hi = _mm_loadu_ps(v + 4);
  const __m128 top = _mm_set1_ps(observed_max), zero = _mm_setzero_ps();
  ok = static_cast<unsigned>(_mm_movemask_ps(_mm_cmple_ps(lo, top)) |
                             (_mm_movemask_ps(_mm_cmple_ps(hi, top)) << 4));
  in = static_cast<unsigned>(_mm_movemask_ps(_mm_cmplt_ps(lo, zero)) |
                             (_mm_movemask_ps(_mm_cmplt_ps(hi, zero)) << 4));
  ok |= (v[8] <= observed_max ? 1u : 0u) << 8;
  in |= (v[8] < 0 ? 1u : 0u) << 8;
#else
  ok = in = 0;
  for (int x = 0; x < 9; ++x) {
    ok |= (v[x] <= observed_max ? 1u : 0u) << x;
    in |= (v[x] < 0 ? 1u : 0u) << x;
  }
#endif
}

void ResetBlock(ExtractScratch::Block& bv) {
  bv.positions.clear();
  bv.colors.clear();
  bv.triangles.clear();
  bv.active.clear();
}

// Pass 1 gives a vertex to every crossed edge with both ends observed, but only cubes with all 8
// corners observed make triangles, and a cube on a block's +x/+y/+z face drops a triangle whose
// neighbour vertex is missing: vertices at the edge of the observed region may be used by no
// triangle. They are dropped here (so every vertex has a normal): a mark per triangle corner, and
// a remap only when some vertex is unused.
void DropUnusedVertices(std::vector<std::uint32_t>& remap, bool colors, TriangleMesh& mesh) {
  const std::size_t n = mesh.positions.size();
  remap.assign(n, 0);
  std::uint32_t* const used = remap.data();
  for (const Triangle& t : mesh.triangles) {
    used[t[0]] = 1;
    used[t[1]] = 1;
    used[t[2]] = 1;
  }
  std::uint32_t next = 0;
  std::size_t v = 0;
  for (; v < n && used[v] != 0; ++v) used[v] = next++;  // the leading run stays in place
  if (v == n) return;
  for (; v < n; ++v) {
    if (used[v] == 0) continue;
    mesh.positions[next] = mesh.positions[v];
    if (colors) mesh.colors[next] = mesh.colors[v];
    used[v] = next++;
  }
  mesh.positions.resize(next);
  if (colors) mesh.colors.resize(next);
  for (Triangle& t : mesh.triangles) t = {used[t[0]], used[t[1]], used[t[2]]};
}
// The blocks owning the 8 neighbour cells of `bv` (null where none, or one without vertices),
// resolved once per block.
std::array<const ExtractScratch::Block*, 8> NeighbourOwners(const ExtractScratch::Block& bv,
                                                            const ExtractScratch& scratch) {
  std::array<const ExtractScratch::Block*, 8> owner{};
  for (std::size_t c = 0; c < 8; ++c) {
    const std::int32_t o = bv.owner[c];
    const ExtractScratch::Block* ob =
        o < 0 ? nullptr : scratch.blocks[static_cast<std::size_t>(o)].get();
    owner[c] = ob != nullptr && ob->has_vertices ? ob : nullptr;
  }
  return owner;
}

// Pass 2 and the gather: triangles of each block's active cubes with global vertex ids, then the
// blocks' vertices and triangles appended in list order.
void AssembleMesh(ExtractScratch& scratch, std::size_t n, const Parallel& pool, bool colors,
                  bool normals, bool drop_unused, TriangleMesh& mesh) {
  const std::vector<McCase>& table = FullTable();
  std::uint32_t total = 0;
  for (std::size_t i = 0; i < n; ++i) {
    ExtractScratch::Block& bv = *scratch.blocks[i];
    bv.offset = total;
    total += static_cast<std::uint32_t>(bv.positions.size());
  }
  pool.For(0, static_cast<std::int64_t>(n), 4, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      ExtractScratch::Block& bv = *scratch.blocks[static_cast<std::size_t>(i)];
      const std::array<const ExtractScratch::Block*, 8> owner = NeighbourOwners(bv, scratch);
      const std::array<std::array<EdgeHome, 12>, 8>& homes = EdgeHomes();
      // A cube inside the block (x, y, z < 7) finds every edge vertex in the block itself, at a
      // fixed offset from its own; its crossed edges were all given vertices in pass 1 (its
      // corners are all observed), so no lookup is checked.
      const std::array<std::int32_t, 12>& local_step = LocalEdgeSteps();
      const auto offset = static_cast<std::int64_t>(bv.offset);
      for (const std::uint32_t cube : bv.active) {
        const auto v = static_cast<int>(cube & 0xFFFFu);
        const int x = v % S, y = (v / S) % S, z = v / (S * S);
        const McCase& cs =
            table[static_cast<std::size_t>((cube >> 16 & 0xFFu) * 64 + (cube >> 24))];
        if (x < S - 1 && y < S - 1 && z < S - 1) {
          const std::int32_t* base = bv.edge_vertex.data() + v * 3;
          for (std::size_t t = 0; t + 2 < 37 && cs[t] >= 0; t += 3) {
            bv.triangles.push_back(
                {static_cast<std::uint32_t>(offset +
                                            base[local_step[static_cast<std::size_t>(cs[t])]]),
                 static_cast<std::uint32_t>(offset +
                                            base[local_step[static_cast<std::size_t>(cs[t + 1])]]),
                 static_cast<std::uint32_t>(
                     offset + base[local_step[static_cast<std::size_t>(cs[t + 2])]])});
          }
          continue;
        }
        // On a +x/+y/+z face: some edges are the neighbours' (missing when the neighbour is not
        // listed or has no vertex there).
        const std::array<EdgeHome, 12>& home = homes[static_cast<std::size_t>(
            (x == S - 1 ? 1 : 0) | (y == S - 1 ? 2 : 0) | (z == S - 1 ? 4 : 0))];
        const auto vertex_of = [&](int edge) -> std::int64_t {
          const EdgeHome& h = home[static_cast<std::size_t>(edge)];
          const ExtractScratch::Block* ob = owner[h.nb];
          if (ob == nullptr) return -1;
          const auto voxel = static_cast<std::uint32_t>(v + h.delta);
          if (((ob->edge_bits[h.axis][voxel >> 3] >> (voxel & 7u)) & 1u) == 0) return -1;
          return static_cast<std::int64_t>(ob->offset) + ob->edge_vertex[voxel * 3 + h.axis];
        };
        for (int t = 0; t + 2 < 37 && cs[static_cast<std::size_t>(t)] >= 0; t += 3) {
          std::int64_t ids[3];
          bool complete = true;
          for (int k = 0; k < 3; ++k) {
            ids[k] = vertex_of(cs[static_cast<std::size_t>(t + k)]);
            complete = complete && ids[k] >= 0;
          }
          if (!complete || ids[0] == ids[1] || ids[1] == ids[2] || ids[0] == ids[2]) continue;
          // The table orients triangles towards the outside of the inside (negative) corners;
          // the observed free space is positive, so that is already the side the surface faces.
          bv.triangles.push_back({static_cast<std::uint32_t>(ids[0]),
                                  static_cast<std::uint32_t>(ids[1]),
                                  static_cast<std::uint32_t>(ids[2])});
        }
      }
    }
  });

  mesh.Clear();
  mesh.positions.reserve(total);
  if (colors) mesh.colors.reserve(total);
  std::size_t tris = 0;
  for (std::size_t i = 0; i < n; ++i) tris += scratch.blocks[i]->triangles.size();
  mesh.triangles.reserve(tris);
  for (std::size_t i = 0; i < n; ++i) {
    const ExtractScratch::Block& bv = *scratch.blocks[i];
    mesh.positions.insert(mesh.positions.end(), bv.positions.begin(), bv.positions.end());
    if (colors) mesh.colors.insert(mesh.colors.end(), bv.colors.begin(), bv.colors.end());
    mesh.triangles.insert(mesh.triangles.end(), bv.triangles.begin(), bv.triangles.end());
  }
  if (drop_unused) DropUnusedVertices(scratch.remap, colors, mesh);
  if (normals) mesh.ComputeVertexNormals();
}

void EnsureBlocks(ExtractScratch& scratch, std::size_t n) {
  if (scratch.blocks.size() < n) scratch.blocks.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!scratch.blocks[i]) scratch.blocks[i] = std::make_unique<ExtractScratch::Block>();
  }
}

// A block's data as pass 1 reads it, in either volume's layout: tsdf, and the weights (TsdfVolume;
// observed where weight > min_weight) or none (FrameTsdf: observed where tsdf <= 1); colours or
// none. All null where the block does not exist.
struct HoodBlock {
  const float* tsdf = nullptr;
  const float* weight = nullptr;
  const Rgb8* color = nullptr;
};

constexpr float kObserved = 1.0f;  // every observed tsdf is <= 1; kUnobserved is above
static_assert(fusion::FrameTsdfBlock::kUnobserved > kObserved);

// Pass 1 for one block of either layout: the corner cache of its 9^3 voxels (its own and the first
// layer of its +x/+y/+z neighbours hood[c], c = dx + 2 dy + 4 dz), unobserved values as
// kUnobserved, with its bit rows, then the vertices on the edges it owns and the cubes that make
// triangles (BlockSurface).
void MeshBlock(ExtractScratch::Block& bv, BlockIndex bi, const std::array<HoodBlock, 8>& hood,
               float min_w, float voxel_m, bool decide, bool colors) {
  constexpr float kUnobserved = fusion::FrameTsdfBlock::kUnobserved;
  unsigned any_in = 0, any_out = 0;
  const auto put_row = [&](int y, int z, const HoodBlock& src, const HoodBlock& next,
                           std::size_t offset) {
    float* dst = bv.value.data() + Ci(0, y, z);
    if (src.tsdf == nullptr) {
      std::fill(dst, dst + S, kUnobserved);
    } else if (src.weight == nullptr) {
      std::memcpy(dst, src.tsdf + offset, S * sizeof(float));
    } else {
      for (std::size_t x = 0; x < static_cast<std::size_t>(S); ++x) {
        dst[x] = src.weight[offset + x] > min_w ? src.tsdf[offset + x] : kUnobserved;
      }
    }
    dst[S] = next.tsdf == nullptr                                    ? kUnobserved
             : next.weight == nullptr || next.weight[offset] > min_w ? next.tsdf[offset]
                                                                     : kUnobserved;
    unsigned ok = 0, in = 0;
    RowBits(dst, kObserved, ok, in);
    bv.observed_bits[static_cast<std::size_t>(z * C + y)] = static_cast<std::uint16_t>(ok);
    bv.inside_bits[static_cast<std::size_t>(z * C + y)] = static_cast<std::uint16_t>(in);
    any_in |= in;
    any_out |= ok & ~in;
  };
  // The block's own rows (y, z < 8) first, their +x ends from hood[1].
  for (int z = 0; z < S; ++z) {
    for (int y = 0; y < S; ++y) {
      put_row(y, z, hood[0], hood[1], static_cast<std::size_t>((z * S + y) * S));
    }
  }
  for (int z = 0; z < C; ++z) {
    for (int y = z < S ? S : 0; y < C; ++y) {
      const int nb_yz = (y >= S ? 2 : 0) | (z >= S ? 4 : 0);
      put_row(y, z, hood[static_cast<std::size_t>(nb_yz)],
              hood[static_cast<std::size_t>(nb_yz | 1)],
              static_cast<std::size_t>(((z & (S - 1)) * S + (y & (S - 1))) * S));
    }
  }
  ResetBlock(bv);
  bv.has_vertices = any_in != 0 && any_out != 0;
  if (!bv.has_vertices) return;
  BlockSurface(
      bv, bi, voxel_m, decide, colors, [&](int x, int y, int z, int axis, float t) -> Rgb8 {
        const int x1 = x + (axis == 0), y1 = y + (axis == 1), z1 = z + (axis == 2);
        const int nb1 = (x1 >= S ? 1 : 0) | (y1 >= S ? 2 : 0) | (z1 >= S ? 4 : 0);
        const Rgb8* own = hood[0].color;
        const Rgb8* other = hood[static_cast<std::size_t>(nb1)].color;
        if (own == nullptr || other == nullptr) return Rgb8{};
        const Rgb8 c0 = own[static_cast<std::size_t>((z * S + y) * S + x)];
        const Rgb8 c1 = other[static_cast<std::size_t>((((z1 & (S - 1)) * S) + (y1 & (S - 1))) * S +
                                                       (x1 & (S - 1)))];
        auto lerp = [t](std::uint8_t a, std::uint8_t c) {
          return static_cast<std::uint8_t>(
              static_cast<float>(a) + t * (static_cast<float>(c) - static_cast<float>(a)) + 0.5f);
        };
        return {lerp(c0.r, c1.r), lerp(c0.g, c1.g), lerp(c0.b, c1.b)};
      });
}

HoodBlock HoodOf(const fusion::TsdfVolume& volume, std::int64_t id) {
  if (id < 0) return {};
  const auto i = static_cast<std::size_t>(id);
  const fusion::TsdfBlock& b = volume.block(i);
  const fusion::TsdfColorBlock* c = volume.color(i);
  return {b.tsdf.data(), b.weight.data(), c != nullptr ? c->data() : nullptr};
}

// Pass 1 over the blocks of scratch.list (each in the volume): owner_of(id) is the list position
// of the volume's block id (>= 0), or -1.
template <typename OwnerOf>
void MeshList(const fusion::TsdfVolume& volume, const Parallel& pool,
              const MarchingCubesConfig& config, ExtractScratch& scratch, OwnerOf&& owner_of) {
  const std::vector<BlockIndex>& list = scratch.list;
  EnsureBlocks(scratch, list.size());
  const float min_w = config.min_weight;
  const float voxel_m = volume.config().voxel_m;
  pool.For(0, static_cast<std::int64_t>(list.size()), 4, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const BlockIndex bi = list[static_cast<std::size_t>(i)];
      ExtractScratch::Block& bv = *scratch.blocks[static_cast<std::size_t>(i)];
      std::array<HoodBlock, 8> hood{};
      for (int c = 0; c < 8; ++c) {
        const BlockIndex nb{bi.x + (c & 1), bi.y + ((c >> 1) & 1), bi.z + ((c >> 2) & 1)};
        const std::int64_t id = volume.FindId(nb);
        hood[static_cast<std::size_t>(c)] = HoodOf(volume, id);
        bv.owner[static_cast<std::size_t>(c)] =
            c == 0 ? static_cast<std::int32_t>(i) : (id < 0 ? -1 : owner_of(id));
      }
      MeshBlock(bv, bi, hood, min_w, voxel_m, config.asymptotic_decider, config.colors);
    }
  });
}

// scratch.list: `blocks` and their existing neighbours (sorted, unique), or every block.
void ListBlocks(const fusion::TsdfVolume& volume, std::span<const BlockIndex> blocks,
                ExtractScratch& scratch) {
  std::vector<BlockIndex>& list = scratch.list;
  list.clear();
  if (blocks.empty()) {
    for (std::size_t i = 0; i < volume.num_blocks(); ++i) list.push_back(volume.block(i).index);
    return;
  }
  list.assign(blocks.begin(), blocks.end());
  // Cubes straddling into a listed block's -x/-y/-z neighbours belong to those neighbours, and the
  // listed block's own boundary cubes need vertices its +x/+y/+z neighbours own: take both in when
  // they exist, so the listed region's surface is closed. Duplicates are removed.
  const std::size_t n = list.size();
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 1; c < 8; ++c) {
      for (int sign : {-1, 1}) {
        const BlockIndex nb{list[i].x + sign * (c & 1), list[i].y + sign * ((c >> 1) & 1),
                            list[i].z + sign * ((c >> 2) & 1)};
        if (volume.FindId(nb) >= 0) list.push_back(nb);
      }
    }
  }
  std::sort(list.begin(), list.end());
  list.erase(std::unique(list.begin(), list.end()), list.end());
}

// Pass 1 over scratch.list, owners through the list position of each volume block.
void MeshListed(const fusion::TsdfVolume& volume, const Parallel& pool,
                const MarchingCubesConfig& config, ExtractScratch& scratch) {
  std::vector<std::int32_t>& position = scratch.position;  // volume block id -> list position
  position.assign(volume.num_blocks(), -1);
  for (std::size_t i = 0; i < scratch.list.size(); ++i) {
    position[static_cast<std::size_t>(volume.FindId(scratch.list[i]))] =
        static_cast<std::int32_t>(i);
  }
  MeshList(volume, pool, config, scratch,
           [&](std::int64_t id) { return position[static_cast<std::size_t>(id)]; });
}

}  // namespace

TriangleMesh ExtractMesh(const fusion::TsdfVolume& volume, const Parallel& pool,
                         std::span<const BlockIndex> blocks, const MarchingCubesConfig& config) {
  ExtractScratch scratch;
  TriangleMesh mesh;
  ExtractMesh(volume, pool, blocks, config, scratch, mesh);
  return mesh;
}

void ExtractMesh(const fusion::TsdfVolume& volume, const Parallel& pool,
                 std::span<const BlockIndex> blocks, const MarchingCubesConfig& config,
                 ExtractScratch& scratch, TriangleMesh& mesh) {
  ListBlocks(volume, blocks, scratch);
  if (blocks.empty()) {
    // Every block, in allocation order: list positions are the volume's own.
    MeshList(volume, pool, config, scratch,
             [](std::int64_t id) { return static_cast<std::int32_t>(id); });
  } else {
    MeshListed(volume, pool, config, scratch);
  }
  AssembleMesh(scratch, scratch.list.size(), pool, config.colors, config.normals,
               config.drop_unused_vertices, mesh);
}

void ExtractMesh(const fusion::FrameTsdf& volume, const Parallel& pool,
                 const MarchingCubesConfig& config, ExtractScratch& scratch, TriangleMesh& mesh) {
  const std::size_t n = volume.num_blocks();
  EnsureBlocks(scratch, n);
  const float voxel_m = volume.config().voxel_m;
  pool.For(0, static_cast<std::int64_t>(n), 4, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const fusion::FrameTsdfBlock& self = volume.block(static_cast<std::size_t>(i));
      const BlockIndex bi = self.index;
      ExtractScratch::Block& bv = *scratch.blocks[static_cast<std::size_t>(i)];
      std::array<HoodBlock, 8> hood{};
      hood[0].tsdf = self.tsdf.data();
      bv.owner[0] = static_cast<std::int32_t>(i);
      for (int c = 1; c < 8; ++c) {
        const std::int32_t o =
            volume.Find({bi.x + (c & 1), bi.y + ((c >> 1) & 1), bi.z + ((c >> 2) & 1)});
        bv.owner[static_cast<std::size_t>(c)] = o;
        if (o >= 0) {
          hood[static_cast<std::size_t>(c)].tsdf =
              volume.block(static_cast<std::size_t>(o)).tsdf.data();
        }
      }
      MeshBlock(bv, bi, hood, 0.0f, voxel_m, config.asymptotic_decider, false);
    }
  });
  AssembleMesh(scratch, n, pool, false, config.normals, config.drop_unused_vertices, mesh);
}

namespace internal {

void ExtractBlockMeshes(const fusion::TsdfVolume& volume, const Parallel& pool,
                        std::span<const BlockIndex> list, std::span<const std::uint8_t> keep,
                        const MarchingCubesConfig& config, ExtractScratch& scratch,
                        std::span<TriangleMesh> out) {
  scratch.list.assign(list.begin(), list.end());
  MeshListed(volume, pool, config, scratch);
  const std::vector<McCase>& table = FullTable();
  const bool colors = config.colors;
  pool.For(0, static_cast<std::int64_t>(list.size()), 64, [&](std::int64_t b, std::int64_t e) {
    // Per neighbour c of the block: its vertex -> this block's local vertex, valid where the
    // entry's high half is this block's stamp (so the maps are never cleared, only grown).
    std::array<std::vector<std::uint64_t>, 8> local;
    std::uint64_t stamp = 0;
    for (std::int64_t i = b; i < e; ++i) {
      const auto is = static_cast<std::size_t>(i);
      if (keep[is] == 0) continue;
      ExtractScratch::Block& bv = *scratch.blocks[is];
      TriangleMesh& mesh = out[is];
      mesh.Clear();
      if (!bv.has_vertices) continue;
      ++stamp;
      const std::array<const ExtractScratch::Block*, 8> owner = NeighbourOwners(bv, scratch);
      for (std::size_t c = 0; c < 8; ++c) {
        if (owner[c] != nullptr && local[c].size() < owner[c]->positions.size()) {
          local[c].resize(owner[c]->positions.size(), 0);
        }
      }
      const auto vertex_of = [&](std::size_t nb, std::uint32_t voxel,
                                 std::uint8_t axis) -> std::int64_t {
        const ExtractScratch::Block* ob = owner[nb];
        if (ob == nullptr) return -1;
        if (((ob->edge_bits[axis][voxel >> 3] >> (voxel & 7u)) & 1u) == 0) return -1;
        const auto v = static_cast<std::size_t>(ob->edge_vertex[voxel * 3 + axis]);
        std::uint64_t& l = local[nb][v];
        if ((l >> 32) != stamp) {
          l = (stamp << 32) | mesh.positions.size();
          mesh.positions.push_back(ob->positions[v]);
          if (colors) mesh.colors.push_back(ob->colors[v]);
        }
        return static_cast<std::int64_t>(l & 0xFFFFFFFFu);
      };
      for (const std::uint32_t cube : bv.active) {
        const auto v = static_cast<int>(cube & 0xFFFFu);
        const int x = v % S, y = (v / S) % S, z = v / (S * S);
        const McCase& cs =
            table[static_cast<std::size_t>((cube >> 16 & 0xFFu) * 64 + (cube >> 24))];
        const std::array<EdgeHome, 12>& home = EdgeHomes()[static_cast<std::size_t>(
            (x == S - 1 ? 1 : 0) | (y == S - 1 ? 2 : 0) | (z == S - 1 ? 4 : 0))];
        for (int t = 0; t + 2 < 37 && cs[static_cast<std::size_t>(t)] >= 0; t += 3) {
          std::int64_t ids[3];
          bool complete = true;
          for (int k = 0; k < 3; ++k) {
            const EdgeHome& h = home[static_cast<std::size_t>(cs[static_cast<std::size_t>(t + k)])];
            ids[k] = vertex_of(h.nb, static_cast<std::uint32_t>(v + h.delta), h.axis);
            complete = complete && ids[k] >= 0;
          }
          // As AssembleMesh: a triangle missing a neighbour's vertex is dropped.
          if (!complete || ids[0] == ids[1] || ids[1] == ids[2] || ids[0] == ids[2]) continue;
          mesh.triangles.push_back({static_cast<std::uint32_t>(ids[0]),
                                    static_cast<std::uint32_t>(ids[1]),
                                    static_cast<std::uint32_t>(ids[2])});
        }
      }
      if (config.normals && !mesh.triangles.empty()) mesh.ComputeVertexNormals();
    }
  });
}

}  // namespace internal
}  // namespace telemesh::meshing
