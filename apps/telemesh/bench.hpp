// `telemesh bench SUITE`: one suite per stage of work, each measured against its peers in the same
// run. The JSON it writes is a contract (docs/benchmarks.md): {"suite", "machine", "input",
// "config", "results": [{"case", "system", "metric", "value", "unit"}]}; extend it, never rename.
#pragma once

#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "telemesh/core/camera.hpp"
#include "telemesh/core/geometry.hpp"
#include "telemesh/core/image.hpp"
#include "telemesh/core/parallel.hpp"
#include "telemesh/core/transform.hpp"

namespace telemesh::app {

struct BenchOptions {
  bool quick = false;    // fits in a minute, for CI
  bool peers = false;    // also run Open3D / PCL (installed by scripts/setup --peers)
  int repetitions = 0;   // 0 = the suite's default
  std::string data_dir;  // ../shared/data or $TELEMESH_DATA
};

struct BenchRecord {
  std::string case_name;  // JSON "case"
  std::string system;     // telemesh, open3d, pcl, seed-NNN
  std::string metric;     // ms_per_frame, fps, fscore_1cm, ... (docs/benchmarks.md lists them)
  double value = 0;
  std::string unit;
  bool published = false;  // a figure from a paper, not measured here
  std::string
      variant;  // optional: which configuration of the system (e.g. Open3D's VoxelBlockGrid)
};

struct SampleStats {
  double median = 0, p90 = 0, mean = 0, min = 0, max = 0;
  std::size_t n = 0;
};
SampleStats Summarize(std::vector<double> samples);

class BenchReport {
 public:
  explicit BenchReport(std::string suite) : suite_(std::move(suite)) {}
  void Add(BenchRecord r) { results_.push_back(std::move(r)); }
  void Add(const std::string& case_name, const std::string& system, const std::string& metric,
           double value, const std::string& unit, const std::string& variant = "") {
    results_.push_back({case_name, system, metric, value, unit, false, variant});
  }
  // Per-frame times in ms: adds ms_per_frame (median), ms_per_frame_p90 and fps (from the median).
  void AddFrameTimes(const std::string& case_name, const std::string& system,
                     const std::vector<double>& ms, const std::string& variant = "");
  // ratio_vs_<other><suffix>: how many times faster `system` is than `other` on every case where
  // both have `metric`; where `other` has several variants, against its fastest.
  void AddSpeedRatios(const std::string& system, const std::string& other,
                      const std::string& metric = "ms_per_frame", const std::string& suffix = "");
  nlohmann::json& input() { return input_; }
  nlohmann::json& config() { return config_; }
  const std::vector<BenchRecord>& results() const { return results_; }

  nlohmann::json ToJson(int threads) const;
  // A fixed-width table on stdout.
  void Print() const;

 private:
  std::string suite_;
  nlohmann::json input_ = nlohmann::json::object();
  nlohmann::json config_ = nlohmann::json::object();
  std::vector<BenchRecord> results_;
};

// CPU model, cores, threads used, OS, build type, git hash.
nlohmann::json MachineInfo(int threads);
// Peak resident memory of this process so far, in MiB (VmHWM).
double PeakRssMb();
// The source tree this binary was built from (for the peer runners in bench/peers/).
std::string SourceDir();
// Runs a peer's shell command and returns what it printed on stdout; nullopt if it could not start
// or exited non-zero.
std::optional<std::string> RunCapture(const std::string& command);

// Suites, one file each (bench_<suite>.cpp). Return an exit code.
int RunBenchSim(const BenchOptions& options, BenchReport& report);
int RunBenchFusion(const BenchOptions& options, BenchReport& report);

// The fusion suite's parts shared by its cases (bench_fusion.cpp).
struct FusionFrames {
  std::vector<DepthImage> depth;
  std::vector<Transform3d> T_world_cam;
  std::vector<std::string> depth_paths;  // the same depth as 16-bit PNGs, for the peers
  PinholeIntrinsics intrinsics;
};
// A surface to score reconstructions against: accuracy and precision from samples of the
// prediction to `surface`, completeness and recall from samples of `seen` (the part of `surface`
// some camera saw, or `surface` itself) to the prediction. Metric names get `suffix` appended.
struct FusionReference {
  const TriangleMesh* surface = nullptr;
  const TriangleMesh* seen = nullptr;
  std::string suffix;
};
// Writes the frame list bench/peers/open3d_tsdf.py reads (a depth PNG and T_world_cam per line).
bool WriteFusionFrameList(const FusionFrames& frames, const std::filesystem::path& path);
// One case at one voxel size: telemesh's TsdfVolume and, with options.peers, Open3D's volumes
// (each with glibc's defaults and tuned malloc), timed and scored against every reference.
void RunFusionCase(const std::string& case_name, const FusionFrames& frames,
                   const std::filesystem::path& frame_list, float voxel_m,
                   std::span<const FusionReference> references, const BenchOptions& options,
                   const std::filesystem::path& scratch, const Parallel& pool, BenchReport& report);
// The simulated room with its exact surface, clean and with Kinect v1 noise
// (bench_fusion_room.cpp); part of the fusion suite.
int RunBenchFusionRoom(const BenchOptions& options, const Parallel& pool,
                       const std::filesystem::path& scratch, BenchReport& report);
int RunBenchTelepresence(const BenchOptions& options, BenchReport& report);
// The texture modes on the studio from held-out views (bench_telepresence_texture.cpp); part of
// the telepresence suite.
int RunBenchTelepresenceTexture(const BenchOptions& options, const Parallel& pool,
                                BenchReport& report);
// `telemesh calibrate`'s acceptance on the studio: the calibration ball against ICP on the scene
// (bench_telepresence_calibration.cpp); part of the telepresence suite.
int RunBenchTelepresenceCalibration(const BenchOptions& options, const Parallel& pool,
                                    BenchReport& report);

}  // namespace telemesh::app
