// owl sim list/render/demos/eval as a user runs them; the demos are read back with python3 + numpy.
#include "run_program.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <unistd.h>

using namespace d2e_test;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  auto d = fs::temp_directory_path() / ("d2e_sim_cli_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(SimCli, ListShowsEveryTask) {
  auto r = run_owl("sim list");
  ASSERT_EQ(r.rc, 0) << r.out;
  for (const char* t : {"reach", "push", "pick_place", "stack", "nav"})
    EXPECT_NE(r.out.find(t), std::string::npos) << t;
  auto j = run_owl("sim list --json");
  EXPECT_NE(j.out.find("\"instruction\":\"go to the red ball\""), std::string::npos) << j.out;
}

TEST(SimCli, RenderWritesAPngOfTheRequestedSize) {
  auto dir = temp_dir("render");
  auto png = (dir / "stack.png").string();
  auto r = run_owl("sim render stack --seed 2 --size 96 -o " + png);
  ASSERT_EQ(r.rc, 0) << r.out;
  std::ifstream f(png, std::ios::binary);
  unsigned char h[24] = {};
  f.read(reinterpret_cast<char*>(h), 24);
  ASSERT_EQ(std::string(reinterpret_cast<char*>(h) + 1, 3), "PNG");
  EXPECT_EQ((h[16] << 24) | (h[17] << 16) | (h[18] << 8) | h[19], 96);  // IHDR width
  EXPECT_EQ((h[20] << 24) | (h[21] << 16) | (h[22] << 8) | h[23], 96);  // IHDR height
  EXPECT_EQ(run_owl("sim render stack --camera nope -o " + png).rc, 1);
  EXPECT_EQ(run_owl("sim render nope -o " + png).rc, 1);
  fs::remove_all(dir);
}

TEST(SimCli, DemosAreReadableWithNumpyAndShardsSplitTheEpisodes) {
  if (std::system("/usr/bin/python3 -c 'import numpy' 2>/dev/null") != 0) GTEST_SKIP() << "python3-numpy not installed";
  auto dir = temp_dir("demos");
  auto out = (dir / "demos").string();
  auto r = run_owl("sim demos reach -n 3 --seed 5 --size 32 -o " + out + " --shard 0/2");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim demos reach -n 3 --seed 5 --size 32 -o " + out + " --shard 1/2");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim demos nav -n 1 --seed 5 --size 32 -o " + out);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("1 episodes written"), std::string::npos) << r.out;
  auto script = (dir / "check.py").string();
  std::ofstream(script) << R"(import glob, json, os, sys
import numpy as np
root = sys.argv[1]
meta = json.load(open(os.path.join(root, "dataset.json")))
assert meta["format"] == "d2e-sim-demos" and meta["image_size"] == 32, meta
eps = {}
for p in sorted(glob.glob(os.path.join(root, "*", "episodes-*.jsonl"))):
    for line in open(p):
        e = json.loads(line)
        eps.setdefault(e["task"], []).append(e["episode"])
        d = os.path.join(root, e["path"])
        img = np.load(os.path.join(d, "images.npy"))
        pro = np.load(os.path.join(d, "proprio.npy"))
        act = np.load(os.path.join(d, "actions.npy"))
        names = meta["tasks"][e["task"]]
        T = e["steps"]
        assert img.dtype == np.uint8 and img.shape == (T, 32, 32, 3), img.shape
        assert pro.dtype == np.float32 and pro.shape == (T, len(names["proprio_names"])), pro.shape
        assert act.dtype == np.float32 and act.shape == (T, len(names["action_names"])), act.shape
        assert np.all(np.abs(act) <= 1.0) and e["success"]
        assert img.std() > 1.0
        assert json.load(open(os.path.join(d, "episode.json")))["seed"] == e["seed"]
        assert not os.path.exists(os.path.join(d, "phases.npy"))  # reach's and nav's experts have no phases
assert sorted(eps["reach"]) == [0, 1, 2], eps
assert eps["nav"] == [0], eps
print("ok")
)";
  auto py = run_program("/usr/bin/python3 " + script + " " + out + " 2>&1");
  EXPECT_EQ(py.rc, 0) << py.out;
  EXPECT_TRUE(fs::exists(fs::path(out) / "reach" / "episodes-0-of-2.jsonl"));
  EXPECT_TRUE(fs::exists(fs::path(out) / "reach" / "episodes-1-of-2.jsonl"));
  EXPECT_TRUE(fs::exists(fs::path(out) / "nav" / "episodes-0-of-1.jsonl"));
  // Another image size into the same folder is refused.
  r = run_owl("sim demos reach -n 1 --size 48 -o " + out);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("32 px"), std::string::npos) << r.out;
  fs::remove_all(dir);
}

TEST(SimCli, EvalReportsSuccessPerTaskAndRejectsBadUsage) {
  auto r = run_owl("sim eval --policy expert -t reach -t push -k 3 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("reach         100.0%"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("push          100.0%"), std::string::npos) << r.out;
  r = run_owl("sim eval --policy noop -t stack -k 2 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("stack           0.0%"), std::string::npos) << r.out;
  // Rollout videos: the first 2 episodes of the task, named by outcome, one frame per step and the final state.
  const auto vids = std::filesystem::temp_directory_path() / ("d2e_sim_videos_" + std::to_string(::getpid()));
  std::filesystem::remove_all(vids);
  r = run_owl("sim eval --policy expert -t reach -k 3 -q --video-episodes 2 --video-size 64 --videos " + vids.string() +
              " --json " + (vids / "e.json").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  for (const char* name : {"reach-000-success.mp4", "reach-001-success.mp4"}) {
    auto probe = run_owl("video probe " + (vids / name).string());
    EXPECT_EQ(probe.rc, 0) << probe.out;
    EXPECT_NE(probe.out.find("Resolution:  64x64"), std::string::npos) << probe.out;
  }
  EXPECT_FALSE(std::filesystem::exists(vids / "reach-002-success.mp4"));
  std::ifstream ej(vids / "e.json");
  const std::string ejs((std::istreambuf_iterator<char>(ej)), std::istreambuf_iterator<char>());
  EXPECT_NE(ejs.find("reach-000-success.mp4"), std::string::npos) << ejs;
  std::filesystem::remove_all(vids);
  EXPECT_EQ(run_owl("sim eval --policy genius -k 1").rc, 1);
  EXPECT_EQ(run_owl("sim eval -t fly -k 1").rc, 1);
  EXPECT_EQ(run_owl("sim demos -o /tmp/x").rc, 2);
  EXPECT_EQ(run_owl("sim demos reach --shard 3/2 -o /tmp/x").rc, 2);
}

// Issue 26: --noise executes the expert's action plus noise and records the expert's own: the states leave the
// clean path (so a policy sees the expert correct from off its path), the recorded actions stay the expert's
// (the gripper exactly +-1), and every episode still succeeds.
TEST(SimCli, DemosWithActionNoiseRecordTheExpertsActionOffItsPath) {
  if (std::system("/usr/bin/python3 -c 'import numpy' 2>/dev/null") != 0) GTEST_SKIP() << "python3-numpy not installed";
  auto dir = temp_dir("noise");
  const std::string clean = (dir / "clean").string(), noisy = (dir / "noisy").string();
  ASSERT_EQ(run_owl("sim demos pick_place -n 3 --seed 2 --size 16 -q -o " + clean).rc, 0);
  auto r = run_owl("sim demos pick_place -n 3 --seed 2 --size 16 -q --noise 0.3 -o " + noisy);
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run_owl("sim demos pick_place -n 1 --size 16 -q -o " + noisy);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("holds demos with action noise 0.3, this run asks for 0"), std::string::npos) << r.out;
  auto script = (dir / "check.py").string();
  std::ofstream(script) << R"(import json, os, sys
import numpy as np
clean, noisy = sys.argv[1], sys.argv[2]
assert json.load(open(os.path.join(noisy, "dataset.json")))["action_noise"] == 0.3
assert "action_noise" not in json.load(open(os.path.join(clean, "dataset.json")))
moved = 0
for k in range(3):
    ep = "pick_place/episode_%06d" % k
    pc, pn = (np.load(os.path.join(r, ep, "proprio.npy")) for r in (clean, noisy))
    ac, an = (np.load(os.path.join(r, ep, "actions.npy")) for r in (clean, noisy))
    assert np.array_equal(pc[0], pn[0]) and np.array_equal(ac[0], an[0])  # same start, same first expert action
    n = min(len(pc), len(pn))
    moved = max(moved, float(np.abs(pc[:n, :3] - pn[:n, :3]).max()))
    assert set(np.unique(an[:, 3])) <= {-1.0, 1.0}, np.unique(an[:, 3])
    # the expert's phase per step (phases.npy): above .. retreat, closing with the gripper command +1
    ph = np.load(os.path.join(noisy, ep, "phases.npy"))
    assert ph.dtype == np.int32 and ph.shape == (len(an),), (ph.dtype, ph.shape)
    assert set(np.unique(ph)) == set(range(8)), np.unique(ph)
    assert np.all(an[ph == 2, 3] == 1.0) and np.all(an[ph <= 1, 3] == -1.0)
    assert np.all(np.abs(an) <= 1.0)
assert moved > 0.005, moved  # the noisy states left the clean path (metres)
print("ok", moved)
)";
  auto py = run_program("/usr/bin/python3 " + script + " " + clean + " " + noisy + " 2>&1");
  EXPECT_EQ(py.rc, 0) << py.out;
  fs::remove_all(dir);
}

// Issue 26: --traces writes what a policy read and did at every step of the first --video-episodes episodes,
// with the block's true position, so that a failing rollout can be read (the place expert's waits were found so).
TEST(SimCli, EvalTracesEachStepsProprioActionAndTheBlock) {
  const auto dir = temp_dir("traces");
  auto r = run_owl("sim eval --policy expert -t pick_place -k 2 -q --video-episodes 1 --traces " + dir.string());
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_FALSE(fs::exists(dir / "pick_place-001.jsonl"));
  std::ifstream f(dir / "pick_place-000.jsonl");
  ASSERT_TRUE(f) << "no trace";
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) lines.push_back(l);
  ASSERT_GT(lines.size(), 20u);
  EXPECT_NE(lines.back().find("\"success\":true"), std::string::npos) << lines.back();
  const std::string steps = "\"steps\":" + std::to_string(lines.size() - 1);
  EXPECT_NE(lines.back().find(steps), std::string::npos) << lines.back() << " (want " << steps << ")";
  double max_z = 0;
  for (size_t i = 0; i + 1 < lines.size(); ++i) {
    const auto& l = lines[i];
    ASSERT_NE(l.find("\"step\":" + std::to_string(i)), std::string::npos) << l;
    ASSERT_NE(l.find("\"proprio\":["), std::string::npos) << l;
    ASSERT_NE(l.find("\"action\":["), std::string::npos) << l;
    ASSERT_NE(l.find("\"goal\":["), std::string::npos) << l;
    const auto o = l.find("\"object\":[");
    ASSERT_NE(o, std::string::npos) << l;
    // object: [x, y, z]: the block is lifted on the way to the bin
    const auto z = l.rfind(',', l.find(']', o));
    max_z = std::max(max_z, std::stod(l.substr(z + 1)));
  }
  EXPECT_GT(max_z, 0.05);
  fs::remove_all(dir);
}

// Issue 28 item 20: a seed is a uint64_t, which CLI11 filled from "-1" by wrapping it to 2^64 - 1 (exit 0);
// now a negative seed, like a video size out of range, is bad usage (exit 2) naming the flag.
TEST(SimCli, NegativeSeedsAndOutOfRangeVideoSizesAreBadUsage) {
  const auto dir = temp_dir("flags");
  for (const std::string& cmd :
       {"sim demos reach -n 1 --size 8 --seed -1 -o " + (dir / "d").string(),
        std::string("sim eval -t reach -k 1 -q --seed -1"), "sim render reach --seed -1 -o " + (dir / "r.png").string(),
        std::string("sim eval -t reach -k 1 -q --video-size 100000")}) {
    auto r = run_owl(cmd);
    EXPECT_EQ(r.rc, 2) << cmd << ": " << r.out;
    EXPECT_NE(r.out.find(cmd.find("--seed") != std::string::npos ? "--seed" : "--video-size"), std::string::npos)
        << r.out;
  }
  EXPECT_FALSE(fs::exists(dir / "d"));
  EXPECT_FALSE(fs::exists(dir / "r.png"));
  // The largest seed is fine.
  EXPECT_EQ(run_owl("sim render reach --size 8 --seed 18446744073709551615 -o " + (dir / "r.png").string()).rc, 0);
  fs::remove_all(dir);
}

}  // namespace
