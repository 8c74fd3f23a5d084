#include "support/test_data.hpp"

#include <atomic>
#include <cstdlib>
#include <random>

#include <unistd.h>

namespace telemesh::testing {
namespace fs = std::filesystem;

fs::path DataRoot() {
  if (const char* env = std::getenv("TELEMESH_DATA"); env && *env) {
    return fs::is_directory(env) ? fs::path(env) : fs::path();
  }
  const fs::path beside = fs::path(TELEMESH_SOURCE_DIR) / ".." / "shared" / "data";
  std::error_code ec;
  return fs::is_directory(beside, ec) ? fs::canonical(beside, ec) : fs::path();
}

fs::path DataDir(const std::string& name) {
  const fs::path root = DataRoot();
  if (root.empty()) return {};
  const fs::path dir = root / name;
  std::error_code ec;
  return fs::is_directory(dir, ec) ? dir : fs::path();
}

ScratchDir::ScratchDir() {
  static std::atomic<int> counter{0};
  std::random_device rd;
  path_ = fs::temp_directory_path() / ("telemesh-test-" + std::to_string(getpid()) + "-" +
                                       std::to_string(counter++) + "-" + std::to_string(rd()));
  fs::create_directories(path_);
}

ScratchDir::~ScratchDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

}  // namespace telemesh::testing
