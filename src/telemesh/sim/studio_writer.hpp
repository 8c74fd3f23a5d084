// Writes a simulated sequence: the rig folder (docs/formats.md, through io::RigFolderWriter) plus
// gt/, the ground truth (layout in docs/simulator.md).
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "telemesh/core/expected.hpp"
#include "telemesh/core/frame.hpp"
#include "telemesh/io/rig_folder.hpp"
#include "telemesh/sim/studio.hpp"

namespace telemesh::sim {

struct StudioWriteOptions {
  std::string color_extension = ".jpg";  // ".jpg" or ".png"
  int jpeg_quality = 90;
  int gt_mesh_every = 1;  // write the people's meshes every n-th frame (0: never)
  bool gt_images = true;  // noise-free depth and body index per camera and frame
};

// Units of gt/<cam>/depth PNGs: 0.2 mm steps (as TUM), up to 13.1 m.
inline constexpr float kGtDepthUnitsPerM = 5000.0f;

class StudioWriter {
 public:
  // Creates `dir` with rig.json (the believed rig), gt/rig.json (the true one), gt/studio.json (the
  // config).
  static Expected<StudioWriter> Create(const std::filesystem::path& dir, const Studio& studio,
                                       const StudioWriteOptions& options = {});
  StudioWriter(StudioWriter&&) noexcept;
  StudioWriter& operator=(StudioWriter&&) noexcept;
  ~StudioWriter();

  // Writes one rendered frame set and its truth; `studio` must be the one that rendered it, just
  // after Render.
  Status Write(const FrameSet& set, const StudioTruth& truth, const Studio& studio);
  Status Close();

 private:
  StudioWriter() = default;
  std::filesystem::path dir_;
  std::optional<io::RigFolderWriter> rig_writer_;
  StudioWriteOptions options_;
  std::FILE* poses_ = nullptr;
  Image<std::uint16_t> gt_depth_;  // reused
};

}  // namespace telemesh::sim
