// Point clouds and triangle meshes as structs of arrays (docs/CONTRIBUTING.md, "Data and
// settings"): each attribute is one contiguous vector, either empty (absent) or as long as
// `positions`.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh {

// Axis-aligned box; empty when min > max on any axis.
struct Aabb {
  Eigen::Vector3f min = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f max = Eigen::Vector3f::Constant(std::numeric_limits<float>::lowest());

  bool Empty() const { return (min.array() > max.array()).any(); }
  void Extend(const Eigen::Vector3f& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  void Extend(const Aabb& b) {
    min = min.cwiseMin(b.min);
    max = max.cwiseMax(b.max);
  }
  bool Contains(const Eigen::Vector3f& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
  Eigen::Vector3f Size() const {
    return Empty() ? Eigen::Vector3f::Zero() : Eigen::Vector3f(max - min);
  }
};

// Source-camera value for "seen by no camera".
inline constexpr std::uint8_t kNoCamera = 255;

struct PointCloud {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals;  // unit length, or empty
  std::vector<Rgb8> colors;              // or empty
  std::vector<std::uint8_t> labels;      // per-point class/person id, or empty

  std::size_t size() const { return positions.size(); }
  bool empty() const { return positions.empty(); }
  // Empties every attribute and keeps the allocations (per-frame reuse, first touch of memory is
  // expensive).
  void Clear();
  void Reserve(std::size_t n, bool with_normals, bool with_colors);
  // Every attribute is empty or as long as positions; every position finite.
  Status Validate() const;
  Aabb Bounds() const;
  // Applies T (points and normals) in place: the cloud moves from frame b to frame a for T = T_a_b.
  void Transform(const Transform3f& T_a_b);
};

using Triangle = std::array<std::uint32_t, 3>;

struct TriangleMesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals;  // per vertex, or empty
  std::vector<Rgb8> colors;              // per vertex, or empty
  std::vector<Eigen::Vector2f> uvs;      // per vertex texture coordinates in [0, 1], or empty
  std::vector<std::uint8_t>
      source_camera;  // per vertex index of the camera whose image textures it, or empty
  std::vector<Triangle> triangles;  // counter-clockwise seen from outside

  std::size_t num_vertices() const { return positions.size(); }
  std::size_t num_triangles() const { return triangles.size(); }
  bool empty() const { return positions.empty(); }
  void Clear();
  // Attributes sized like positions (or empty), indices in range, positions finite; the error names
  // the first offending attribute or triangle.
  Status Validate() const;
  Aabb Bounds() const;
  void Transform(const Transform3f& T_a_b);
  // Area-weighted vertex normals from the triangles (replaces `normals`).
  void ComputeVertexNormals();
  // Total surface area.
  double Area() const;
};

}  // namespace telemesh
