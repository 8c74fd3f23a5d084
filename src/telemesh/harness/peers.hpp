// Peer runners (bench/peers/): the benchmark hands Open3D and PCL exactly the depth our pipeline
// fused, runs each as its own process and reads the JSON object it prints on stdout:
// {"sets": [i...], "fuse_ms": [...], "mesh_ms": [...], "triangles": [...], "meshes": {"i":
// "a.ply"}} (per frame set; "triangles" and "meshes" optional; other keys are kept in `json`).
#pragma once

#include <cstddef>
#include <filesystem>
#include <map>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "telemesh/core/error.hpp"
#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/harness/suite.hpp"
#include "telemesh/pipeline/capture.hpp"

namespace telemesh::harness {

// glibc settings under which the peers allocate fastest here (docs/benchmarks.md, "Machine and peer
// facts"); peers run both ways.
inline constexpr const char* kMallocTuned =
    "MALLOC_TRIM_THRESHOLD_=68719476736 MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TOP_PAD_=268435456";

struct PeerRun {
  std::vector<std::size_t> sets;
  std::vector<double> fuse_ms, mesh_ms, triangles;
  std::map<std::size_t, std::filesystem::path> meshes;  // by frame set
  nlohmann::json json;                                  // everything it printed
};

// Parses a peer's stdout. kCorrupt naming what is wrong when it is not one JSON object with "sets",
// "fuse_ms" and "mesh_ms" as equally long non-empty arrays of numbers (and "triangles", "meshes" of
// the right types where present).
Expected<PeerRun> ParsePeerOutput(std::string_view text);

// Runs `command` in a shell (with kMallocTuned in its environment when tuned_malloc), its stderr
// into `log`, and parses what it printed. kIo with the last line of its stderr that says something
// when it could not start or exited non-zero; ParsePeerOutput's errors otherwise.
Expected<PeerRun> RunPeer(const std::string& command, bool tuned_malloc,
                          const std::filesystem::path& log);

// The last line of a log that says something (not "Aborted" or "core dumped"), at most 300
// characters; "" when there is none.
std::string LastLogLine(const std::filesystem::path& log);

// Warns through the context that peer `what` did not run, with the reason.
void WarnPeerFailed(const SuiteContext& context, const std::string& what, const Error& error);

// "3,9,15": the frame-set list a peer's --sets / --save-sets take.
std::string JoinSets(const std::vector<std::size_t>& sets);

// Processes `set` and writes each camera's input as the pipeline left it (the undistorted, cleaned
// depth with the pixels outside the mask zeroed, the ideal intrinsics, the camera-to-world pose) as
// DIR/set<index>_cam<k>.png and one line of `list` each (the format bench/peers/open3d_capture.py
// documents). T_world_rig is the identity (a fixed rig).
Status ExportSet(pipeline::CapturePipeline& pipe, const Rig& rig, const FrameSet& set,
                 std::size_t index, const Parallel& pool, const std::filesystem::path& dir,
                 std::ostream& list);

// The command line of bench/peers/open3d_capture.py on `list` with our truncation and depth range;
// volume "legacy", "vbg" or "vbg-centred"; `save` (a JoinSets list) writes those sets' meshes.
std::string Open3dCommand(const std::string& source_dir, const std::filesystem::path& list,
                          float voxel_m, const pipeline::CaptureConfig& config, int threads,
                          const std::string& save, const std::filesystem::path& mesh_dir,
                          const char* volume = "legacy");

}  // namespace telemesh::harness
