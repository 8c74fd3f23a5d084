#include "telemesh/meshing/block_mesh_store.hpp"

#include <algorithm>
#include <cstring>

#include "telemesh/meshing/internal/block_meshes.hpp"

namespace telemesh::meshing {
namespace {

using fusion::BlockIndex;

BlockIndex Offset(BlockIndex b, int c, int sign) {
  return {b.x + sign * (c & 1), b.y + sign * ((c >> 1) & 1), b.z + sign * ((c >> 2) & 1)};
}

bool SameMesh(const TriangleMesh& a, const TriangleMesh& b) {
  return a.positions.size() == b.positions.size() && a.triangles.size() == b.triangles.size() &&
         a.colors.size() == b.colors.size() &&
         std::equal(a.positions.begin(), a.positions.end(), b.positions.begin()) &&
         std::equal(a.triangles.begin(), a.triangles.end(), b.triangles.begin()) &&
         std::equal(
             a.colors.begin(), a.colors.end(), b.colors.begin(),
             [](const Rgb8& x, const Rgb8& y) { return x.r == y.r && x.g == y.g && x.b == y.b; });
}

}  // namespace

BlockMeshStore::BlockMeshStore(const MarchingCubesConfig& config) : config_(config) {}

const BlockMesh* BlockMeshStore::Find(BlockIndex index) const {
  const auto it = meshes_.find(fusion::BlockKey(index));
  return it == meshes_.end() ? nullptr : &it->second;
}

std::vector<const BlockMesh*> BlockMeshStore::Meshes() const {
  std::vector<const BlockMesh*> out;
  out.reserve(meshes_.size());
  for (const auto& [key, m] : meshes_) out.push_back(&m);
  std::sort(out.begin(), out.end(),
            [](const BlockMesh* a, const BlockMesh* b) { return a->index < b->index; });
  return out;
}

TriangleMesh BlockMeshStore::Assemble() const {
  TriangleMesh mesh;
  const std::vector<const BlockMesh*> all = Meshes();
  std::size_t vertices = 0, triangles = 0;
  for (const BlockMesh* m : all) {
    vertices += m->mesh.positions.size();
    triangles += m->mesh.triangles.size();
  }
  mesh.positions.reserve(vertices);
  mesh.triangles.reserve(triangles);
  const bool colors = config_.colors, normals = config_.normals;
  for (const BlockMesh* m : all) {
    const auto base = static_cast<std::uint32_t>(mesh.positions.size());
    mesh.positions.insert(mesh.positions.end(), m->mesh.positions.begin(), m->mesh.positions.end());
    if (colors) mesh.colors.insert(mesh.colors.end(), m->mesh.colors.begin(), m->mesh.colors.end());
    if (normals) {
      mesh.normals.insert(mesh.normals.end(), m->mesh.normals.begin(), m->mesh.normals.end());
    }
    for (const Triangle& t : m->mesh.triangles) {
      mesh.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
    }
  }
  return mesh;
}

void BlockMeshStore::Clear() {
  meshes_.clear();
  version_ = 0;
}

BlockMeshDelta BlockMeshStore::Update(const fusion::TsdfVolume& volume,
                                      std::span<const BlockIndex> dirty, const Parallel& pool) {
  BlockMeshDelta delta;
  if (dirty.empty()) return delta;
  // The blocks to re-mesh: the cubes reading a dirty voxel belong to its block or to the block's
  // -x/-y/-z neighbours (flag 1, by volume block id; a neighbour the volume no longer has may still
  // hold an old mesh, to remove). Marching cubes runs over those and their +x/+y/+z neighbours,
  // whose vertices their cubes use (flag 2).
  flags_.assign(volume.num_blocks(), 0);
  std::vector<BlockIndex> gone;
  for (const BlockIndex& b : dirty) {
    for (int c = 0; c < 8; ++c) {
      const BlockIndex nb = Offset(b, c, -1);
      const std::int64_t id = volume.FindId(nb);
      if (id >= 0) {
        flags_[static_cast<std::size_t>(id)] |= 1;
      } else if (Find(nb) != nullptr) {
        gone.push_back(nb);
      }
    }
  }
  for (std::size_t id = 0; id < flags_.size(); ++id) {
    if ((flags_[id] & 1) == 0) continue;
    const BlockIndex b = volume.block(id).index;
    for (int c = 0; c < 8; ++c) {
      const std::int64_t nb = volume.FindId(Offset(b, c, 1));
      if (nb >= 0) flags_[static_cast<std::size_t>(nb)] |= 2;
    }
  }
  list_.clear();
  keep_.clear();
  for (std::size_t id = 0; id < flags_.size(); ++id) {
    if ((flags_[id] & 2) == 0) continue;
    list_.push_back(volume.block(id).index);
    keep_.push_back(flags_[id] & 1);
  }
  if (out_.size() < list_.size()) out_.resize(list_.size());
  MarchingCubesConfig config = config_;
  config.drop_unused_vertices = false;
  internal::ExtractBlockMeshes(volume, pool, list_, keep_, config, scratch_,
                               std::span<TriangleMesh>(out_.data(), list_.size()));

  const std::uint64_t next = version_ + 1;
  const auto apply = [&](BlockIndex b, TriangleMesh* fresh) {
    const std::uint64_t key = fusion::BlockKey(b);
    const auto it = meshes_.find(key);
    const bool has = fresh != nullptr && !fresh->triangles.empty();
    if (it == meshes_.end()) {
      if (!has) return;
      meshes_.emplace(key, BlockMesh{b, next, std::move(*fresh)});
      delta.added.push_back(b);
    } else if (!has) {
      meshes_.erase(it);
      delta.removed.push_back(b);
    } else if (!SameMesh(it->second.mesh, *fresh)) {
      std::swap(it->second.mesh, *fresh);  // the old buffers go back to the scratch
      it->second.version = next;
      delta.changed.push_back(b);
    }
  };
  for (std::size_t i = 0; i < list_.size(); ++i) {
    if (keep_[i] != 0) apply(list_[i], &out_[i]);
  }
  std::sort(gone.begin(), gone.end());
  gone.erase(std::unique(gone.begin(), gone.end()), gone.end());
  for (const BlockIndex& b : gone) apply(b, nullptr);
  for (auto* l : {&delta.added, &delta.changed, &delta.removed}) std::sort(l->begin(), l->end());
  if (!delta.empty()) version_ = next;
  return delta;
}

}  // namespace telemesh::meshing
