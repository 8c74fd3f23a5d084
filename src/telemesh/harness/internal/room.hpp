// The simulated room as a benchmark input, shared by the suites that fuse it (fusion_room.cpp,
// scan_suite.cpp; not the harness's API): its frames on the true trajectory and the part of its
// exact surface the cameras saw.
#pragma once

#include <filesystem>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/harness/internal/fusion.hpp"
#include "telemesh/sim/room_scan.hpp"

namespace telemesh::harness {

// Renders frames 0, stride, 2 stride, ... of the scan; keeps their depth and true poses and writes
// the depth as 16-bit PNGs into `dir` (which must exist) for the peers.
Expected<FusionFrames> RenderRoomFrames(sim::RoomScan& scan, int count, int stride,
                                        const std::filesystem::path& dir, const Parallel& pool);

// The room's triangles (split into triangles of at most 2 cm edge) that every 10th of `frames`
// (and the last) sees within 4 m; `frames` must hold exact (noise-free) depth of `camera`.
TriangleMesh RoomSeenSurface(const TriangleMesh& room, const FusionFrames& frames,
                             const CameraModel& camera);

}  // namespace telemesh::harness
