// Test helpers: the shared real-data folder and scratch folders.
#pragma once

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

namespace telemesh::testing {

// $TELEMESH_DATA if set, else ../shared/data beside the repository root; empty if neither exists.
std::filesystem::path DataRoot();

// The folder `name` under DataRoot(), or empty if it is absent.
std::filesystem::path DataDir(const std::string& name);

// A fresh empty folder under the system temp dir, removed when the object dies.
class ScratchDir {
 public:
  ScratchDir();
  ~ScratchDir();
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace telemesh::testing

// Skips (visibly, as skipped, never passed) when a shared data folder is missing.
#define TELEMESH_REQUIRE_DATA(var, name)                                \
  const std::filesystem::path var = ::telemesh::testing::DataDir(name); \
  if (var.empty()) GTEST_SKIP() << "shared data '" << (name) << "' not found (set TELEMESH_DATA)"
