// Map files (fusion/map_file.hpp): a saved map reads back bit for bit, including the blocks a
// BlockSwap holds on disk; a broken file is an error naming it and what is wrong; a failed save
// leaves the previous map in place.
#include <gtest/gtest.h>

#include <unistd.h>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "telemesh/fusion/block_swap.hpp"
#include "telemesh/fusion/map_file.hpp"

namespace telemesh::fusion {
namespace {

std::filesystem::path TempPath(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("telemesh-map-test-" + std::to_string(getpid()) + "-" + name);
}

// A volume of `n` blocks along a line with distinct, valid voxel values and colours.
TsdfVolume MakeVolume(int n, bool colors) {
  TsdfConfig config;
  config.voxel_m = 0.02f;
  config.truncation_m = 0.08f;
  TsdfVolume v(config);
  for (int b = 0; b < n; ++b) {
    const BlockIndex index{b - n / 2, (b * 7) % 5 - 2, -b};
    TsdfBlock& block = v.Allocate(index);
    for (int i = 0; i < kBlockVoxels; ++i) {
      block.tsdf[static_cast<std::size_t>(i)] =
          std::sin(0.37f * static_cast<float>(i + 11 * b)) * 0.99f;
      block.weight[static_cast<std::size_t>(i)] = static_cast<float>((i + b) % 9);
    }
    if (colors) {
      TsdfColorBlock& c = v.AllocateColor(index);
      for (int i = 0; i < kBlockVoxels; ++i) {
        c[static_cast<std::size_t>(i)] = {static_cast<std::uint8_t>(i),
                                          static_cast<std::uint8_t>(b),
                                          static_cast<std::uint8_t>(i ^ b)};
      }
    }
  }
  return v;
}

// Every block of `a` is in `b` with the same bytes, and the counts agree.
void ExpectSameBlocks(const TsdfVolume& a, const TsdfVolume& b) {
  ASSERT_EQ(a.num_blocks(), b.num_blocks());
  ASSERT_EQ(a.has_color(), b.has_color());
  for (std::size_t i = 0; i < a.num_blocks(); ++i) {
    const TsdfBlock& x = a.block(i);
    const std::int64_t j = b.FindId(x.index);
    ASSERT_GE(j, 0) << "block " << i << " missing";
    const TsdfBlock& y = b.block(static_cast<std::size_t>(j));
    EXPECT_EQ(std::memcmp(x.tsdf.data(), y.tsdf.data(), sizeof(x.tsdf)), 0);
    EXPECT_EQ(std::memcmp(x.weight.data(), y.weight.data(), sizeof(x.weight)), 0);
    if (a.has_color()) {
      EXPECT_EQ(std::memcmp(a.color(i)->data(), b.color(static_cast<std::size_t>(j))->data(),
                            sizeof(TsdfColorBlock)),
                0);
    }
  }
}

TEST(MapFile, RoundTripsBlocksColoursAndPose) {
  const TsdfVolume v = MakeVolume(40, true);
  const auto path = TempPath("roundtrip.tmap");
  MapInfo info;
  info.frames = 123;
  info.T_world_cam_last = Transform3d::FromAxisAngle(Eigen::Vector3d(0.3, 1, 0.2).normalized(), 0.7,
                                                     Eigen::Vector3d(1.5, -2, 0.25));
  ASSERT_TRUE(SaveMap(path, v, nullptr, info));
  auto loaded = LoadMap(path);
  ASSERT_TRUE(loaded) << loaded.error().message;
  EXPECT_FLOAT_EQ(loaded->info.voxel_m, 0.02f);
  EXPECT_FLOAT_EQ(loaded->info.truncation_m, 0.08f);
  EXPECT_FLOAT_EQ(loaded->volume.config().voxel_m, 0.02f);
  EXPECT_EQ(loaded->info.frames, 123u);
  EXPECT_EQ(loaded->info.blocks, 40u);
  ASSERT_TRUE(loaded->info.T_world_cam_last.has_value());
  EXPECT_LT((loaded->info.T_world_cam_last->t - info.T_world_cam_last->t).norm(), 1e-12);
  EXPECT_LT((loaded->info.T_world_cam_last->R - info.T_world_cam_last->R).norm(), 1e-9);
  ExpectSameBlocks(v, loaded->volume);
  // Compressed: well under the blocks' bytes in memory.
  EXPECT_LT(std::filesystem::file_size(path), 40 * (sizeof(TsdfBlock) + sizeof(TsdfColorBlock)));
  std::filesystem::remove(path);
}

TEST(MapFile, SavesTheBlocksASwapHoldsOnDisk) {
  TsdfVolume v = MakeVolume(60, true);
  const TsdfVolume all = MakeVolume(60, true);
  const auto swap_path = TempPath("swap.pack");
  auto swap = BlockSwap::Create(swap_path);
  ASSERT_TRUE(swap);
  auto moved = swap->SwapOut(v, Eigen::Vector3f::Zero(), 5.0f);
  ASSERT_TRUE(moved);
  ASSERT_GT(*moved, 10u);
  ASSERT_LT(*moved, 60u);
  const auto path = TempPath("swapped.tmap");
  ASSERT_TRUE(SaveMap(path, v, &*swap, {}));
  EXPECT_EQ(swap->stored_blocks(), *moved);  // saving leaves the swap as it was
  auto loaded = LoadMap(path);
  ASSERT_TRUE(loaded) << loaded.error().message;
  ExpectSameBlocks(all, loaded->volume);
  std::filesystem::remove(path);
  std::filesystem::remove(swap_path);
}

std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}
void WriteAll(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary) << bytes;
}

TEST(MapFile, BrokenFilesAreErrorsNamingTheFileAndTheProblem) {
  const TsdfVolume v = MakeVolume(8, false);
  const auto path = TempPath("broken.tmap");
  ASSERT_TRUE(SaveMap(path, v, nullptr, {}));
  const std::string good = ReadAll(path);
  const auto expect_error = [&](const std::string& bytes, ErrorCode code, const std::string& what) {
    WriteAll(path, bytes);
    auto r = LoadMap(path);
    ASSERT_FALSE(r) << what;
    EXPECT_EQ(r.error().code, code) << r.error().message;
    EXPECT_NE(r.error().message.find(path.string()), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find(what), std::string::npos) << r.error().message;
  };
  expect_error("not a map at all", ErrorCode::kCorrupt, "TMAP");
  expect_error(good.substr(0, good.size() - 100), ErrorCode::kCorrupt, "block");
  expect_error(good.substr(0, 30), ErrorCode::kCorrupt, "header");
  std::string version = good;
  version[4] = 9;
  expect_error(version, ErrorCode::kUnsupported, "version 9");
  std::string voxel = good;
  const auto at = voxel.find("\"voxel_m\":");
  ASSERT_NE(at, std::string::npos);
  voxel.replace(at, 10, "\"voxel_x\":");
  expect_error(voxel, ErrorCode::kCorrupt, "voxel_m");
  // A flipped byte inside the first block's compressed bytes.
  std::string flipped = good;
  const std::size_t header =
      12 + (static_cast<unsigned char>(good[8]) | (static_cast<unsigned char>(good[9]) << 8));
  flipped[header + 4 + 20] = static_cast<char>(flipped[header + 4 + 20] ^ 0x55);
  expect_error(flipped, ErrorCode::kCorrupt, "block 0");
  std::filesystem::remove(path);
  auto missing = LoadMap(TempPath("does-not-exist.tmap"));
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
}

TEST(MapFile, AFailedSaveKeepsThePreviousMap) {
  const auto dir = TempPath("keep");
  std::filesystem::create_directories(dir);
  const auto path = dir / "map.tmap";
  ASSERT_TRUE(SaveMap(path, MakeVolume(5, false), nullptr, {}));
  const std::string before = ReadAll(path);
  // The temporary file cannot be created: a folder stands where it would go.
  std::filesystem::create_directories(dir / "map.tmap.partial");
  auto st = SaveMap(path, MakeVolume(9, false), nullptr, {});
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, ErrorCode::kIo);
  EXPECT_NE(st.error().message.find(path.string()), std::string::npos);
  EXPECT_EQ(ReadAll(path), before);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace telemesh::fusion
