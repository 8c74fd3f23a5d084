// telemesh record SOURCE --out DIR: any source (dataset, recording, Azure .mkv, sim:// live
// simulator) into a rig folder with lossless depth (PNG or zstd), with a progress bar and a
// summary.
#include <chrono>
#include <csignal>
#include <cstdio>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli.hpp"
#include "open_source.hpp"
#include "progress.hpp"
#include "telemesh/io/replay.hpp"

namespace telemesh::app {
namespace {

struct RecordArgs {
  std::string source;
  std::string out;
  std::int64_t frames = 0;  // 0: all (a live source: until interrupted)
  std::string depth = "png";
  std::string color = "jpg";
  std::string format;
  bool skip_bad = false;
  bool json = false;
  bool no_progress = false;
};

volatile std::sig_atomic_t g_record_stop = 0;
void OnRecordSignal(int) { g_record_stop = 1; }

nlohmann::json BadFramesJson(const std::vector<io::BadFrame>& bad) {
  nlohmann::json j = nlohmann::json::array();
  for (const io::BadFrame& b : bad)
    j.push_back({{"position", b.position}, {"error", b.error.message}});
  return j;
}

int RunRecord(const RecordArgs& a) {
  io::SourceOptions source_options;
  source_options.format = a.format;
  auto opened = OpenAnySource(a.source, Pool(), source_options);
  if (!opened) return Fail(opened.error());
  const std::int64_t size = (*opened)->size();
  io::ReplayOptions ro;
  ro.skip_bad = a.skip_bad;
  io::ReplaySource source(std::move(*opened), ro);
  io::RigFolderWriteOptions wo;
  wo.depth_format = a.depth;
  wo.color_extension = "." + a.color;
  auto writer = io::RigFolderWriter::Create(a.out, source.rig(), wo);
  if (!writer) return Fail(writer.error());
  const std::int64_t total =
      a.frames > 0 ? (size >= 0 ? std::min(a.frames, size) : a.frames) : size;
  spdlog::info("record: {} -> {} ({} depth{})", source.Describe(), a.out, a.depth,
               total < 0 ? ", until interrupted" : "");
  std::signal(SIGINT, OnRecordSignal);
  std::signal(SIGTERM, OnRecordSignal);
  Progress progress("record", total, !a.no_progress && !a.json);
  const auto t0 = std::chrono::steady_clock::now();
  std::int64_t sets = 0, frames = 0;
  FrameSet set;
  while (!g_record_stop && (a.frames <= 0 || sets < a.frames)) {
    auto more = source.Next(set);
    if (!more) return Fail(more.error());
    if (!*more) break;
    set.index = sets;  // stream positions, so that a replay yields the same sequence
    if (auto st = writer->Write(set); !st) return Fail(st.error());
    ++sets;
    frames += static_cast<std::int64_t>(set.frames.size());
    progress.Update(sets);
  }
  progress.Finish();
  if (auto st = writer->Close(); !st) return Fail(st.error());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::uint64_t bytes = writer->image_bytes();
  const double mb_s = seconds > 0 ? static_cast<double>(bytes) / 1e6 / seconds : 0.0;
  for (const io::BadFrame& b : source.bad_frames()) {
    spdlog::warn("bad frame at position {}: {}", b.position, b.error.message);
  }
  if (sets == 0) return Fail(Error{ErrorCode::kNotFound, a.source + ": no frames to record"});
  if (a.json) {
    return WriteJson({{"source", a.source},
                      {"out", a.out},
                      {"depth_format", a.depth},
                      {"frame_sets", sets},
                      {"frames", frames},
                      {"bytes", bytes},
                      {"seconds", seconds},
                      {"mb_per_s", mb_s},
                      {"bad_frames", BadFramesJson(source.bad_frames())}},
                     "-");
  }
  std::fputs(
      fmt::format("recorded {} frame set(s), {} frame(s) into {}: {:.1f} MB of images in {:.2f} s "
                  "({:.1f} MB/s), {} bad frame(s)\n",
                  sets, frames, a.out, static_cast<double>(bytes) / 1e6, seconds, mb_s,
                  source.bad_frames().size())
          .c_str(),
      stdout);
  return kExitOk;
}

}  // namespace

void RegisterRecord(CLI::App& app) {
  auto a = std::make_shared<RecordArgs>();
  CLI::App* sub = app.add_subcommand(
      "record", "record any source (dataset, recording, .mkv, sim://) into a rig folder");
  sub->add_option("source", a->source, "dataset folder, rig folder, .mkv file or sim:// URL")
      ->required();
  sub->add_option("--out", a->out, "rig folder to write")->required();
  sub->add_option("--frames", a->frames,
                  "frame sets to record (0: all; a live source: until Ctrl-C)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--depth", a->depth, "depth file format")
      ->capture_default_str()
      ->check(CLI::IsMember({"png", "zstd"}));
  sub->add_option("--color", a->color, "colour file format")
      ->capture_default_str()
      ->check(CLI::IsMember({"jpg", "png"}));
  sub->add_option("--format", a->format,
                  "force the source format (tum, 7scenes, ...; default: detected)");
  sub->add_flag("--skip-bad", a->skip_bad, "report frames that fail to read and carry on");
  sub->add_flag("--json", a->json, "print the summary as JSON");
  sub->add_flag("--no-progress", a->no_progress, "no progress bar");
  OnRun(sub, [a] { return RunRecord(*a); });
}

}  // namespace telemesh::app
