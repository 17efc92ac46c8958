// The `owl data` commands end to end: synth -> fsl -> inspect, determinism across thread
// counts, and the exit codes and messages for bad input and bad usage.
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace fs = std::filesystem;

namespace {

using Result = d2e_test::ProgramResult;
Result run(const std::string& args) { return d2e_test::run_owl(args); }

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

std::string dir(const std::string& name) {
  fs::path p = fs::path(D2E_BINARY_DIR) / "test-output" / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

}  // namespace

TEST(OwlData, SynthFslInspectIsDeterministicAcrossThreads) {
  std::string d = dir("owl_data_cli");
  auto r = run("data synth -n 30000 --per-episode 8000 -o " + d + "/events.jsonl");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run("data fsl " + d + " -o " + d + "/a --seq-len 4096 --tau 100 -j 1");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("4 episodes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("30000 events"), std::string::npos) << r.out;
  r = run("data fsl " + d + "/events.jsonl -o " + d + "/b --seq-len 4096 --tau 100 -j 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  for (const char* f : {"tokens.npy", "attention_mask.npy", "sequences.jsonl", "episodes.jsonl", "vocab.json"})
    EXPECT_EQ(slurp(fs::path(d) / "a" / f), slurp(fs::path(d) / "b" / f)) << f;
  r = run("data inspect " + d + "/a -n 1 --chars 200 --decode");
  ASSERT_EQ(r.rc, 0) << r.out;
  for (const char* want :
       {"tokens/sequence: mean", "padding ratio", "events: ", "frames/sequence", "clamped mouse deltas",
        "--- sequence 0", "<EVENT_START><SCREEN>", "<IMG_CONTEXT>x256", "screen t="})
    EXPECT_NE(r.out.find(want), std::string::npos) << want << "\n" << r.out;
  EXPECT_EQ(r.out.find("WARNING"), std::string::npos) << r.out;
  // tau 0 and a small image budget give a different, still valid dataset.
  r = run("data fsl " + d + " -o " + d + "/c --seq-len 512 --tau 0 --image-tokens 64 -j 2");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run("data inspect " + d + "/c -n 0");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("x 512 tokens"), std::string::npos) << r.out;
  r = run("data vocab");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("\"<VK_255>\""), std::string::npos);
  // Ids on top of a host tokenizer: the dataset uses them and records the host's pad id.
  {
    std::ofstream f(d + "/tokenizer.json");
    f << R"({"model":{"vocab":{"hello":0,"<|endoftext|>":1,"world":2}},"added_tokens":[{"id":3,"content":"<img>"},{"id":4,"content":"</img>"},{"id":5,"content":"<IMG_CONTEXT>"}]})";
  }
  r = run("data vocab --host-tokenizer " + d + "/tokenizer.json -o " + d + "/vocab.json");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("291 added after host size 6"), std::string::npos) << r.out;
  r = run("data fsl " + d + " -o " + d + "/h --seq-len 2048 --host-tokenizer " + d + "/tokenizer.json");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run("data inspect " + d + "/h -n 1 --chars 80");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("pad id 1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("<EVENT_START><SCREEN>"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("WARNING"), std::string::npos) << r.out;
  r = run("data fsl " + d + " -o " + d + "/s --seq-len 2048 --image-preset smolvlm");
  ASSERT_EQ(r.rc, 0) << r.out;
  r = run("data inspect " + d + "/s -n 1 --chars 200");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("<fake_token_around_image><global-img><image>x64<fake_token_around_image>"), std::string::npos)
      << r.out;
}

// A gameplay corpus folder (owl corpus record's layout: manifest.json with "d2e_corpus") keeps the
// train/test split of its manifest in `owl data events`, whatever the path hash would say, and leaves
// failed episodes out; an explicit --test-fraction splits by hash instead.
TEST(OwlData, EventsOfACorpusKeepItsManifestSplit) {
  const fs::path d = dir("owl_data_corpus_split");
  const fs::path corpus = d / "corpus";
  const std::string samples = std::string(D2E_SHARED_DIR) + "/testdata/owamcap/";
  // three episodes of one real recording: a train one, a test one, a failed one
  const char* ids[] = {"game-000", "game-001", "game-002"};
  for (const char* id : ids) {
    fs::create_directories(corpus / id);
    fs::copy_file(samples + "0.5.1.mcap", corpus / id / (std::string(id) + ".mcap"));
    fs::copy_file(samples + "0.5.1.mkv", corpus / id / "0.5.1.mkv");
  }
  {
    std::ofstream m(corpus / "manifest.json");
    m << R"({"d2e_corpus": 1, "episodes": [
      {"id": "game-000", "status": "ok", "split": "test", "files": {"mcap": "game-000/game-000.mcap"}},
      {"id": "game-001", "status": "ok", "split": "train", "files": {"mcap": "game-001/game-001.mcap"}},
      {"id": "game-002", "status": "failed", "split": "train", "files": {"mcap": "game-002/game-002.mcap"}}]})";
  }
  auto splits = [&](const fs::path& out) {
    std::map<std::string, std::string> by_path;
    std::ifstream in(out / "episodes.jsonl");
    for (std::string line; std::getline(in, line);) {
      auto j = nlohmann::json::parse(line);
      by_path[j["path"].get<std::string>()] = j["split"].get<std::string>();
    }
    return by_path;
  };
  // (the folder given with a trailing slash: paths are compared normalised)
  auto r = run("data events " + corpus.string() + "/ -o " + (d / "ev").string() + " --intervals all");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("2 usable episode(s), 1 failed/interrupted left out"), std::string::npos) << r.out;
  auto s = splits(d / "ev");
  EXPECT_EQ(
      s, (std::map<std::string, std::string>{{"game-000/game-000.mcap", "test"}, {"game-001/game-001.mcap", "train"}}));
  EXPECT_NE(slurp(d / "ev" / "test" / "events.jsonl").find("game-000"), std::string::npos);
  EXPECT_EQ(slurp(d / "ev" / "test" / "events.jsonl").find("game-001"), std::string::npos);
  r = run("data events " + corpus.string() + " -o " + (d / "ev0").string() + " --intervals all --test-fraction 0");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("the corpus manifest's train/test split is not used"), std::string::npos) << r.out;
  s = splits(d / "ev0");
  EXPECT_EQ(s["game-000/game-000.mcap"], "train");
  EXPECT_EQ(s["game-001/game-001.mcap"], "train");
  // a corpus whose episode folders are symbolic links (a view of some games of another corpus) keeps its
  // manifest's split too: the held-out episode stayed in training when the paths were compared unresolved
  const fs::path view = d / "view";
  fs::create_directories(view);
  for (const char* id : ids) fs::create_directory_symlink(fs::absolute(corpus / id), view / id);
  fs::copy_file(corpus / "manifest.json", view / "manifest.json");
  r = run("data events " + view.string() + " -o " + (d / "ev-view").string() + " --intervals all");
  ASSERT_EQ(r.rc, 0) << r.out;
  s = splits(d / "ev-view");
  ASSERT_EQ(s.size(), 2u) << r.out;
  for (const auto& [path, split] : s)
    EXPECT_EQ(split, path.find("game-000") != std::string::npos ? "test" : "train") << path;
  fs::remove_all(d);
}

TEST(OwlData, BadInputAndUsage) {
  std::string d = dir("owl_data_cli_bad");
  {
    std::ofstream f(d + "/bad.jsonl");
    f << "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":1,\"vk\":65,\"event_type\":\"press\"}\n"
         "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":2,\"vk\":400,\"event_type\":\"press\"}\n";
  }
  auto r = run("data fsl " + d + "/bad.jsonl -o " + d + "/out");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("vk outside 0..255"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d + "/out/meta.json"));
  r = run("data fsl " + d + "/bad.jsonl -o " + d + "/out --on-bad skip");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("1 unencodable"), std::string::npos) << r.out;
  {
    std::ofstream f(d + "/broken.jsonl");
    f << "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":1,\"vk\":65,\"event_type\":\"press\"}\n{oops\n";
  }
  r = run("data fsl " + d + "/broken.jsonl -o " + d + "/out2");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("broken.jsonl:2"), std::string::npos) << r.out;
  r = run("data fsl " + d + "/missing.jsonl -o " + d + "/out3");
  EXPECT_EQ(r.rc, 1) << r.out;
  r = run("data inspect " + d);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("meta.json"), std::string::npos) << r.out;
  r = run("data fsl " + d + "/bad.jsonl -o " + d + "/out --seq-len 0");
  EXPECT_EQ(r.rc, 2) << r.out;
  r = run("data fsl " + d + "/bad.jsonl -o " + d + "/out --tau -5");
  EXPECT_EQ(r.rc, 2) << r.out;
  r = run("data fsl --help");
  EXPECT_EQ(r.rc, 0);
  EXPECT_NE(r.out.find("--seq-len"), std::string::npos);
}

TEST(OwlData, FslWarnsWhenItWritesNoSequence) {
  std::string d = dir("owl_data_fsl_empty");
  {
    std::ofstream f(d + "/keys.jsonl");
    f << "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":1,\"vk\":65,\"event_type\":\"press\"}\n"
         "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":2,\"vk\":65,\"event_type\":\"release\"}\n";
    std::ofstream e(d + "/empty.jsonl");
  }
  // keyboard only, image-less sequences dropped: 0 sequences, said on stderr with the reason
  auto r = run("data fsl " + d + "/keys.jsonl -o " + d + "/out --drop-imageless");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("warning: wrote 0 sequences"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no screen frame"), std::string::npos) << r.out;
  r = run("data fsl " + d + "/empty.jsonl -o " + d + "/out2");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("warning: wrote 0 sequences"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no episodes"), std::string::npos) << r.out;
  // one sequence: no warning
  r = run("data fsl " + d + "/keys.jsonl -o " + d + "/out3");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(r.out.find("warning"), std::string::npos) << r.out;
  fs::remove_all(d);
}
