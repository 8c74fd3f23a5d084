#include "telemesh/harness/peers.hpp"

#include <gtest/gtest.h>

#include "support/test_data.hpp"

namespace telemesh::harness {
namespace {

namespace fs = std::filesystem;

// The peer's stderr, in a folder of this test process's own.
fs::path LogPath() {
  static const testing::ScratchDir dir;
  return dir.path() / "peer.log";
}

TEST(RunPeer, ParsesThePeersJson) {
  const auto run =
      RunPeer(R"(printf '%s' '{"sets": [0, 2], "fuse_ms": [1.5, 2.5], "mesh_ms": [0.5, 0.25], )"
              R"("triangles": [100, 200], "meshes": {"2": "/tmp/set2.ply"}, "points": [7, 8]}')",
              false, LogPath());
  ASSERT_TRUE(run) << run.error().message;
  EXPECT_EQ(run->sets, (std::vector<std::size_t>{0, 2}));
  EXPECT_EQ(run->fuse_ms, (std::vector<double>{1.5, 2.5}));
  EXPECT_EQ(run->mesh_ms, (std::vector<double>{0.5, 0.25}));
  EXPECT_EQ(run->triangles, (std::vector<double>{100, 200}));
  ASSERT_EQ(run->meshes.size(), 1u);
  EXPECT_EQ(run->meshes.at(2), fs::path("/tmp/set2.ply"));
  EXPECT_EQ(run->json["points"][1], 8);  // what else it printed is kept
}

TEST(RunPeer, TunedMallocSetsTheEnvironment) {
  const auto run = RunPeer(
      R"(sh -c 'printf "{\"sets\": [0], \"fuse_ms\": [$MALLOC_TOP_PAD_], \"mesh_ms\": [1]}"')",
      true, LogPath());
  ASSERT_TRUE(run) << run.error().message;
  EXPECT_EQ(run->fuse_ms, (std::vector<double>{268435456}));
}

TEST(RunPeer, RejectsMalformedOutput) {
  const struct {
    const char* command;
    const char* error;
  } cases[] = {
      {"printf 'not json'", "peer output: not a JSON object: 'not json'"},
      {"printf '[1, 2]'", "peer output: not a JSON object"},
      {R"(printf '{"sets": [0], "fuse_ms": [1]}')",
       R"(peer output: "mesh_ms" is missing or not an array of numbers)"},
      {R"(printf '{"sets": [0, 1], "fuse_ms": [1], "mesh_ms": [1, 2]}')",
       "peer output: 2 sets but 1 fuse_ms and 2 mesh_ms"},
      {R"(printf '{"sets": [], "fuse_ms": [], "mesh_ms": []}')", R"(peer output: "sets" is empty)"},
      {R"(printf '{"sets": [-1], "fuse_ms": [1], "mesh_ms": [1]}')",
       R"(peer output: "sets" holds a value that is not an index)"},
      {R"(printf '{"sets": [0], "fuse_ms": ["1"], "mesh_ms": [1]}')",
       R"(peer output: "fuse_ms" is missing or not an array of numbers)"},
      {R"(printf '{"sets": [0], "fuse_ms": [1], "mesh_ms": [1], "triangles": 5}')",
       R"(peer output: "triangles" is not an array of numbers)"},
      {R"(printf '{"sets": [0], "fuse_ms": [1], "mesh_ms": [1], "meshes": {"x": "a.ply"}}')",
       R"(peer output: "meshes" entry 'x' is not set index -> path)"},
  };
  for (const auto& c : cases) {
    const auto run = RunPeer(c.command, false, LogPath());
    ASSERT_FALSE(run) << c.command;
    EXPECT_EQ(run.error().code, ErrorCode::kCorrupt) << c.command;
    EXPECT_EQ(run.error().message.substr(0, std::string(c.error).size()), c.error)
        << run.error().message;
  }
}

TEST(RunPeer, AFailedPeerReportsTheLastLineOfItsStderr) {
  const auto run = RunPeer(
      "sh -c 'echo loading >&2; echo \"RuntimeError: no volume\" >&2; echo Aborted >&2; "
      "exit 134'",
      false, LogPath());
  ASSERT_FALSE(run);
  EXPECT_EQ(run.error().code, ErrorCode::kIo);
  EXPECT_EQ(run.error().message, "did not start or exited with an error: RuntimeError: no volume");
  EXPECT_EQ(LastLogLine(LogPath()), "RuntimeError: no volume");
  EXPECT_EQ(LastLogLine(LogPath().string() + ".missing"), "");
}

TEST(JoinSets, CommaSeparated) {
  EXPECT_EQ(JoinSets({3, 9, 15}), "3,9,15");
  EXPECT_EQ(JoinSets({}), "");
}

}  // namespace
}  // namespace telemesh::harness
