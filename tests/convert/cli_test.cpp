// `owl convert vpt` and `owl convert csgo` end to end: fixture episodes converted by the program,
// then read by owl's own tools (mcap info / doctor, messages validate) and turned into training
// data by `owl data events` and `owl data fsl`.
#include "fixtures.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

using namespace d2e;
using namespace d2e::convert_test;
using d2e_test::run_owl;
namespace fs = std::filesystem;

namespace {

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

std::map<std::string, uint64_t> topic_counts(const std::string& events_jsonl) {
  std::map<std::string, uint64_t> n;
  std::istringstream in(slurp(events_jsonl));
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) n[nlohmann::json::parse(line).at("topic").get<std::string>()]++;
  return n;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace

TEST(Cli, VptEpisodesGoThroughOwlsToolsAndTheDataPipeline) {
  const std::string d = dir("cli_vpt");
  for (int i = 0; i < 3; ++i) vpt_episode(d + "/vpt/10.0", "player-" + std::to_string(i), vpt_script(60, 10 + i));
  {  // player-2: line 31 cut short
    std::string p = d + "/vpt/10.0/player-2.jsonl", text = slurp(p);
    size_t pos = 0;
    for (int i = 0; i < 30; ++i) pos = text.find('\n', pos) + 1;
    std::ofstream(p, std::ios::binary | std::ios::trunc) << text.substr(0, pos + 50) << "\n" << text.substr(pos);
  }
  auto r = run_owl("convert vpt '" + d + "/vpt' -o '" + d + "/mcap' -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "player-0.jsonl -> " + d + "/mcap/player-0.mcap: complete, 60 ticks")) << r.out;
  EXPECT_TRUE(contains(r.out, "player-2.mcap: partial, 30 ticks")) << r.out;
  EXPECT_TRUE(contains(r.out, "problem: " + d + "/vpt/10.0/player-2.jsonl: line 31 (tick 30): not valid JSON"))
      << r.out;
  EXPECT_TRUE(
      contains(r.out, "3 episode(s) of 3 found: 2 complete, 1 partial, 0 skipped (already converted), 0 failed"))
      << r.out;

  const std::string m0 = d + "/mcap/player-0.mcap";
  auto info = run_owl("mcap info '" + m0 + "'");
  EXPECT_EQ(info.rc, 0) << info.out;
  EXPECT_TRUE(contains(info.out, "exists")) << info.out;  // the referenced mp4 is found
  EXPECT_TRUE(contains(info.out, "d2e_convert")) << info.out;
  auto doctor = run_owl("mcap doctor '" + d + "/mcap/player-0.mcap' '" + d + "/mcap/player-1.mcap' '" + d +
                        "/mcap/player-2.mcap'");
  EXPECT_EQ(doctor.rc, 0) << doctor.out;
  auto valid = run_owl("messages validate '" + d + "/mcap/player-0.mcap' '" + d + "/mcap/player-2.mcap'");
  EXPECT_EQ(valid.rc, 0) << valid.out;
  EXPECT_TRUE(contains(valid.out, "2 files: 2 ok, 0 failed")) << valid.out;

  auto ev = run_owl("data events '" + d + "/mcap' -o '" + d + "/events' --intervals all");
  ASSERT_EQ(ev.rc, 0) << ev.out;
  EXPECT_TRUE(contains(ev.out, "3 episodes (3 train, 0 test, 0 skipped files)")) << ev.out;
  EXPECT_TRUE(contains(ev.out, "bad input skipped: 0 (unsupported 0, out of range 0, missing media 0)")) << ev.out;
  auto counts = topic_counts(d + "/events/train/events.jsonl");
  EXPECT_EQ(counts["screen"], 60u + 60u + 31u);  // every frame referenced (none out of the video's range)
  EXPECT_GT(counts["keyboard"], 20u);
  EXPECT_GT(counts["mouse/raw"], 60u);
  auto fsl = run_owl("data fsl '" + d + "/events' -o '" + d + "/fsl' --split train");
  ASSERT_EQ(fsl.rc, 0) << fsl.out;
  EXPECT_TRUE(fs::exists(d + "/fsl/tokens.npy"));
  auto meta = nlohmann::json::parse(slurp(d + "/fsl/meta.json"));
  EXPECT_GT(meta.dump().size(), 10u);

  // a second run finds them done; a shard is a part; bad usage is exit 2, a missing input exit 1
  auto again = run_owl("convert vpt '" + d + "/vpt' -o '" + d + "/mcap' -q");
  EXPECT_EQ(again.rc, 0);
  EXPECT_TRUE(contains(again.out, "0 complete, 0 partial, 3 skipped")) << again.out;
  auto shard = run_owl("convert vpt '" + d + "/vpt' -o '" + d + "/shard' -q --shard 1/2");
  EXPECT_EQ(shard.rc, 0);
  EXPECT_TRUE(contains(shard.out, "1 episode(s) in shard 1/2 of 3 found: 1 complete")) << shard.out;
  EXPECT_TRUE(fs::exists(d + "/shard/player-1.mcap"));
  EXPECT_FALSE(fs::exists(d + "/shard/player-0.mcap"));
  EXPECT_EQ(run_owl("convert vpt '" + d + "/vpt' -o '" + d + "/x' --shard 2/2").rc, 2);
  EXPECT_EQ(run_owl("convert vpt '" + d + "/vpt' -o '" + d + "/x' --keys some").rc, 2);
  EXPECT_EQ(run_owl("convert vpt -o '" + d + "/x'").rc, 2);
  auto missing = run_owl("convert vpt '" + d + "/nowhere' -o '" + d + "/x'");
  EXPECT_EQ(missing.rc, 1);
  EXPECT_TRUE(contains(missing.out, d + "/nowhere: no such file or directory")) << missing.out;
  // progress lines on stderr when it is not a terminal
  auto progress = run_owl("convert vpt '" + d + "/vpt' -o '" + d + "/mcap' --overwrite");
  EXPECT_EQ(progress.rc, 0);
  EXPECT_TRUE(contains(progress.out, "convert vpt")) << progress.out;
  EXPECT_TRUE(contains(progress.out, "3/3 episodes")) << progress.out;
}

// Issue 28 item 5: a source video saved as NAME.mcap, converted into its own folder with --video-ext .mcap, would
// be replaced by the output that references it; the episode fails instead (exit 1) and the video is untouched.
TEST(Cli, VptOutputThatIsTheSourceVideoIsRefused) {
  const std::string d = dir("cli_vpt_same");
  vpt_episode(d + "/v", "ep", vpt_script(10));
  fs::rename(d + "/v/ep.mp4", d + "/v/ep.mcap");
  const std::string before = slurp(d + "/v/ep.mcap");
  auto r = run_owl("convert vpt '" + d + "/v' -o '" + d + "/v' --video-ext .mcap -q");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_TRUE(contains(r.out, "ep.jsonl: FAILED: ")) << r.out;
  EXPECT_TRUE(contains(r.out, "is the same file as")) << r.out;
  EXPECT_TRUE(slurp(d + "/v/ep.mcap") == before) << "the source video was changed";
  // The same through a symlink: the output folder holds a link named like the output to the video.
  fs::create_directories(d + "/out");
  fs::create_symlink(d + "/v/ep.mcap", d + "/out/ep.mcap");
  r = run_owl("convert vpt '" + d + "/v' -o '" + d + "/out' --video-ext .mcap -q");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_TRUE(contains(r.out, "is the same file as")) << r.out;
  EXPECT_TRUE(slurp(d + "/v/ep.mcap") == before) << "the source video was changed";
  // Into another folder it converts, referencing the video.
  r = run_owl("convert vpt '" + d + "/v' -o '" + d + "/mcap' --video-ext .mcap -q");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "ep.mcap: complete, 10 ticks")) << r.out;
}

TEST(Cli, CsgoFilesGoThroughOwlsToolsAndTheDataPipeline) {
  const std::string d = dir("cli_csgo");
  fs::create_directories(d + "/dataset_dm_expert_othermaps");
  write_csgo_hdf5(d + "/dataset_dm_expert_othermaps/hdf5_dm_nuke_expert_1.hdf5", csgo_script(64, 1));
  write_csgo_hdf5(d + "/dataset_dm_expert_othermaps/hdf5_dm_nuke_expert_2.hdf5", csgo_script(48, 2), {.missing_y = 40});
  write_csgo_hdf5(d + "/dataset_dm_expert_othermaps/hdf5_dm_nuke_expert_3.hdf5", csgo_script(20, 3));
  fs::resize_file(d + "/dataset_dm_expert_othermaps/hdf5_dm_nuke_expert_3.hdf5",
                  fs::file_size(d + "/dataset_dm_expert_othermaps/hdf5_dm_nuke_expert_3.hdf5") / 3);
  auto r = run_owl("convert csgo '" + d + "' -o '" + d + "/mcap' -q --preset ultrafast");
  EXPECT_EQ(r.rc, 1) << r.out;  // one file could not be converted at all
  EXPECT_TRUE(contains(r.out, "hdf5_dm_nuke_expert_1.mcap: complete, 64 ticks, 64 frames (screen 64")) << r.out;
  EXPECT_TRUE(contains(r.out, "hdf5_dm_nuke_expert_2.mcap: partial, 40 ticks")) << r.out;
  EXPECT_TRUE(contains(r.out, "frame 40: dataset 'frame_40_y' is missing")) << r.out;
  EXPECT_TRUE(contains(r.out, "hdf5_dm_nuke_expert_3.hdf5: FAILED: ")) << r.out;
  EXPECT_TRUE(contains(r.out, "truncated HDF5 file")) << r.out;
  EXPECT_TRUE(contains(r.out, "1 complete, 1 partial, 0 skipped (already converted), 1 failed")) << r.out;
  EXPECT_TRUE(contains(r.out, "owl: 1 episode(s) could not be converted")) << r.out;
  EXPECT_FALSE(fs::exists(d + "/mcap/hdf5_dm_nuke_expert_3.mcap"));
  EXPECT_FALSE(fs::exists(d + "/mcap/hdf5_dm_nuke_expert_3.mkv"));

  const std::string m1 = d + "/mcap/hdf5_dm_nuke_expert_1.mcap", m2 = d + "/mcap/hdf5_dm_nuke_expert_2.mcap";
  auto info = run_owl("mcap info '" + m1 + "'");
  EXPECT_EQ(info.rc, 0) << info.out;
  EXPECT_TRUE(contains(info.out, "hdf5_dm_nuke_expert_1.mkv")) << info.out;
  EXPECT_TRUE(contains(info.out, "exists")) << info.out;
  EXPECT_EQ(run_owl("mcap doctor '" + m1 + "' '" + m2 + "'").rc, 0);
  auto valid = run_owl("messages validate '" + m1 + "' '" + m2 + "'");
  EXPECT_EQ(valid.rc, 0) << valid.out;
  auto probe = run_owl("video probe --json '" + d + "/mcap/hdf5_dm_nuke_expert_1.mkv'");
  ASSERT_EQ(probe.rc, 0) << probe.out;
  auto pj = nlohmann::json::parse(probe.out);
  EXPECT_EQ(pj["frame_types"]["B"], 0);
  EXPECT_EQ(pj["frame_count"], 64);
  EXPECT_EQ(pj["keyframe_interval_frames"]["max"], 30.0);

  auto ev = run_owl("data events '" + d + "/mcap' -o '" + d + "/events' --intervals all");
  ASSERT_EQ(ev.rc, 0) << ev.out;
  EXPECT_TRUE(contains(ev.out, "2 episodes (2 train")) << ev.out;
  EXPECT_TRUE(contains(ev.out, "bad input skipped: 0 (unsupported 0, out of range 0, missing media 0)")) << ev.out;
  auto counts = topic_counts(d + "/events/train/events.jsonl");
  // 16 fps frames, kept by the 20 Hz screen rate
  EXPECT_EQ(counts["screen"], 64u + 40u);
  auto fsl = run_owl("data fsl '" + d + "/events' -o '" + d + "/fsl' --split train");
  ASSERT_EQ(fsl.rc, 0) << fsl.out;
  EXPECT_TRUE(fs::exists(d + "/fsl/tokens.npy"));

  auto again = run_owl("convert csgo '" + d + "/dataset_dm_expert_othermaps/hdf5_dm_nuke_expert_1.hdf5' -o '" + d +
                       "/mcap' -q --preset ultrafast");
  EXPECT_EQ(again.rc, 0);
  EXPECT_TRUE(contains(again.out, "skipped (already converted, complete)")) << again.out;
  EXPECT_EQ(run_owl("convert csgo '" + d + "' -o '" + d + "/x' --fps 0").rc, 2);
  EXPECT_EQ(run_owl("convert csgo '" + d + "' -o '" + d + "/x' --fps 16/0").rc, 2);
  EXPECT_EQ(run_owl("convert csgo '" + d + "' -o '" + d + "/x' --channels bgra").rc, 2);
}
