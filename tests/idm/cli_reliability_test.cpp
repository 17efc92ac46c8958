// Issue 28 ("Reliability, round 2"), the `owl idm train|label` items, against the real owl binary on a
// tiny real run: inputs are never written over, crafted files are refused before they cost memory,
// out-of-range flags are usage errors (exit 2), bad run files are bad input (exit 1) naming the file
// and the field, and a damaged checkpoint is refused rather than used.
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

using Result = d2e_test::ProgramResult;
Result owl(const std::string& args) { return d2e_test::run_owl(args); }

const fs::path& root() {
  static fs::path p = fs::path(D2E_BINARY_DIR) / "test-output" / "idm_cli_reliability";
  return p;
}
std::string at(const std::string& name) { return (root() / name).string(); }
std::string shared_testdata() {
  const char* env = std::getenv("D2E_SHARED_DIR");  // overrides the configured folder
  return std::string(env && *env ? env : D2E_SHARED_DIR) + "/testdata/owamcap";
}
std::string video() { return shared_testdata() + "/0.5.1.mkv"; }

std::string bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}
void write(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary | std::ios::trunc) << s; }

// A copy of the run (or another directory) to damage.
std::string copy_of(const std::string& from, const std::string& name) {
  const fs::path to = root() / name;
  fs::remove_all(to);
  fs::copy(at(from), to, fs::copy_options::recursive);
  return to.string();
}

// The run with one config.json field set (a dotted path, e.g. "model.lm.ffn").
std::string run_with(const std::string& name, const std::string& field, const json& value) {
  const std::string dir = copy_of("run", name);
  json c = json::parse(bytes(fs::path(dir) / "config.json"));
  json* o = &c;
  std::string path = field;
  for (size_t dot; (dot = path.find('.')) != std::string::npos; path = path.substr(dot + 1))
    o = &(*o)[path.substr(0, dot)];
  (*o)[path] = value;
  write(fs::path(dir) / "config.json", c.dump());
  return dir;
}

// `owl idm label` on the first 0.1 s of the shared recording's video (2 screens: about a second).
std::string label_cmd(const std::string& model, const std::string& out, const std::string& extra = "") {
  return "idm label " + video() + " --model " + model + " -o " + out + " -q --threads 1 --max-duration 0.1 " + extra;
}

size_t lines(const std::string& s) { return size_t(std::count(s.begin(), s.end(), '\n')); }

class IdmCliReliability : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    fs::create_directories(root());
    if (fs::exists(root() / "run" / "model.safetensors")) return;
    auto r = owl("data events " + shared_testdata() + "/0.5.1.mcap -o " + at("ev") +
                 " --intervals all --mouse-from-absolute");
    ASSERT_EQ(r.rc, 0) << r.out;
    r = owl("data fsl " + at("ev") + " -o " + at("fsl") + " --seq-len 256 --image-tokens 4 --split train");
    ASSERT_EQ(r.rc, 0) << r.out;
    // a model much smaller than tiny (32 px, 4 tokens per frame, LM 64 x 2): two steps take a second
    write(root() / "micro.json", R"({"preset": "tiny",
      "model": {"name": "micro", "vision": {"image_size": 32, "patch_size": 8, "hidden": 32, "layers": 1, "heads": 2,
                "mlp": 64}, "lm": {"hidden": 64, "layers": 2, "heads": 4, "kv_heads": 2, "ffn": 128}}})");
    r = owl("idm train " + at("fsl") + " -o " + at("run.tmp") + " --config " + at("micro.json") +
            " --steps 2 --micro-batch 1 --threads 1 --no-progress");
    ASSERT_EQ(r.rc, 0) << r.out;
    fs::remove_all(root() / "run");
    fs::rename(root() / "run.tmp", root() / "run");
  }
};

}  // namespace

// Item 2: the few-shot prefix recording is an input; an output over it is refused before the model loads.
TEST_F(IdmCliReliability, LabelNeverWritesOverThePrefixRecording) {
  const fs::path dir = root() / "prefix";
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::copy_file(shared_testdata() + "/0.5.1.mcap", dir / "gt.mcap");
  fs::create_symlink(video(), dir / "0.5.1.mkv");  // the recording's video, where its screens point
  const std::string before = bytes(dir / "gt.mcap");
  for (const std::string& out : {(dir / "gt.mcap").string(), (dir / "." / "gt.mcap").string()}) {
    auto r = owl(label_cmd(at("run"), out, "--prefix " + (dir / "gt.mcap").string()));
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_NE(r.out.find("is the same file as the input"), std::string::npos) << r.out;
  }
  EXPECT_TRUE(bytes(dir / "gt.mcap") == before);
  EXPECT_FALSE(fs::exists(dir / "gt.mcap.tmp"));
}

// Items 4 and 6: the run directory is never the --init run nor a dataset.
TEST_F(IdmCliReliability, TrainNeverWritesIntoItsInitRunOrADataset) {
  const std::string init = copy_of("run", "init_run");
  const std::string weights = bytes(fs::path(init) / "model.safetensors"), cfg = bytes(fs::path(init) / "config.json");
  for (const std::string& arg : {init, init + "/model.safetensors", init + "/./checkpoint.pt"}) {
    auto r = owl("idm train " + at("fsl") + " --init " + arg + " -o " + init + " --steps 1 --no-progress");
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_NE(r.out.find("is the --init run"), std::string::npos) << r.out;
  }
  EXPECT_TRUE(bytes(fs::path(init) / "model.safetensors") == weights);
  EXPECT_TRUE(bytes(fs::path(init) / "config.json") == cfg);
  const std::string data = copy_of("fsl", "fsl_copy");
  const std::string vocab = bytes(fs::path(data) / "vocab.json");
  for (const std::string& args : {data + " -o " + data, at("fsl") + " --val " + data + " -o " + data + "/."}) {
    auto r = owl("idm train " + args + " --config " + at("micro.json") + " --steps 1 --no-progress");
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_NE(r.out.find("is the dataset"), std::string::npos) << r.out;
  }
  EXPECT_TRUE(bytes(fs::path(data) / "vocab.json") == vocab);
  EXPECT_FALSE(fs::exists(fs::path(data) / "config.json"));
}

// Item 15: the loader and sample-stream sizes are bounded before any work (they used to allocate until killed).
TEST_F(IdmCliReliability, TrainBoundsWorkersWeightsAndPrefetch) {
  for (const char* flag : {"--workers 40000", "--workers 0", "-w 1e15", "-w nan", "-w -1", "--prefetch 1000000"}) {
    auto r = owl("idm train " + at("fsl") + " -o " + at("bounded") + " --steps 1 --no-progress " + flag);
    EXPECT_EQ(r.rc, 2) << flag << ": " << r.out;
  }
  EXPECT_FALSE(fs::exists(root() / "bounded"));
}

// Item 16: the weights' shapes are checked against the config before the model is built (a config that asks
// for 0.6 GB of parameters is refused from the safetensors header, or from the checkpoint's size).
TEST_F(IdmCliReliability, ConfigIsCheckedAgainstTheWeightsBeforeTheModelIsBuilt) {
  const std::string big = run_with("big_ffn", "model.lm.ffn", 400000);
  auto r = owl(label_cmd(big, at("big.mcap")));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("model.safetensors: tensor lm.layers.0.down_proj.weight is F32 [64,128], the model " + big +
                       "/config.json describes expects F32 [64,400000]"),
            std::string::npos)
      << r.out;
  fs::remove(fs::path(big) / "model.safetensors");
  r = owl(label_cmd(big, at("big.mcap")));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("checkpoint.pt: "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cannot hold the model"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(root() / "big.mcap"));
}

// Item 17: a frame list longer than the sequence's tokens is refused when the dataset opens.
TEST_F(IdmCliReliability, TrainBoundsFramesPerSequence) {
  const std::string data = copy_of("fsl", "fsl_frames");
  std::ifstream in(fs::path(data) / "sequences.jsonl");
  std::string line, text;
  while (std::getline(in, line)) {
    json l = json::parse(line);
    json frames = json::array();
    for (int k = 0; k < 2000; ++k)
      for (const auto& f : l["frames"]) frames.push_back(f);
    l["frames"] = frames;
    text += l.dump() + "\n";
  }
  in.close();
  write(fs::path(data) / "sequences.jsonl", text);
  auto r = owl("idm train " + data + " -o " + at("frames_run") + " --config " + at("micro.json") +
               " --steps 1 --threads 1 --no-progress");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(data + "/sequences.jsonl:1: "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" frames for "), std::string::npos) << r.out;
}

// Items 18 and 22: a run records its weights' checksums; a checkpoint changed afterwards is refused, and a
// damaged one without a record is bad input naming the file, without libtorch's backtrace.
TEST_F(IdmCliReliability, DamagedCheckpointIsRefused) {
  const json sums = json::parse(bytes(root() / "run" / "checksums.json"));
  EXPECT_EQ(sums["format"], "d2e-idm-checksums/1");
  for (const char* f : {"checkpoint.pt", "model.safetensors"}) {
    ASSERT_EQ(sums["files"][f].size(), 1u) << f;
    EXPECT_EQ(sums["files"][f][0]["size"].get<uint64_t>(), fs::file_size(root() / "run" / f)) << f;
  }
  const std::string run = copy_of("run", "flipped");
  fs::remove(fs::path(run) / "model.safetensors");  // so that label reads checkpoint.pt
  std::string ck = bytes(fs::path(run) / "checkpoint.pt");
  for (size_t i = ck.size() / 2; i < ck.size() / 2 + 4096; ++i) ck[i] = char(~ck[i]);
  write(fs::path(run) / "checkpoint.pt", ck);
  auto r = owl(label_cmd(run, at("flipped.mcap")));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(run + "/checkpoint.pt: corrupt"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(root() / "flipped.mcap"));
  r = owl("idm train " + at("fsl") + " -o " + run + " --resume --threads 1 --no-progress");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(run + "/checkpoint.pt: corrupt"), std::string::npos) << r.out;
  // truncated, and no record to check it against: libtorch's error, named, in one line
  fs::remove(fs::path(run) / "checksums.json");
  write(fs::path(run) / "checkpoint.pt", ck.substr(0, ck.size() / 2));
  for (const std::string& cmd :
       {label_cmd(run, at("truncated.mcap")), "idm train " + at("fsl") + " -o " + run + " --resume --no-progress"}) {
    r = owl(cmd);
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_NE(r.out.find("owl: error: " + run + "/checkpoint.pt: not a readable d2e checkpoint"), std::string::npos)
        << r.out;
    EXPECT_LE(lines(r.out), 3u) << r.out;  // the error and the "not verified" warning, no backtrace
  }
  // an intact copy labels
  r = owl(label_cmd(at("run") + "/checkpoint.pt", at("intact.mcap")));
  EXPECT_EQ(r.rc, 0) << r.out;
}

// Items 20 and 21: out-of-range flags of idm label are usage errors.
TEST_F(IdmCliReliability, LabelFlagsOutOfRangeAreUsageErrors) {
  for (const char* flag :
       {"--window 0", "--window -5", "--tau-ms 1e300", "--tau-ms nan", "--top-p -1", "--top-p 5", "--top-p 0",
        "--temperature nan", "--temperature -1", "--prefix-tokens -1", "--max-duration -1", "--max-duration nan",
        "--segment-overlap -5", "--trim-chunk -1", "--trim-chunk 0", "--threads -4", "--max-new-tokens 0"}) {
    auto r = owl(label_cmd(at("run"), at("flags.mcap"), flag));
    EXPECT_EQ(r.rc, 2) << flag << ": " << r.out;
  }
  EXPECT_FALSE(fs::exists(root() / "flags.mcap"));
}

// Items 20 and 23: bad values in a run's config.json are bad input naming the file and the field.
TEST_F(IdmCliReliability, BadRunConfigValuesNameTheFileAndTheField) {
  struct Case {
    const char* field;
    json value;
    const char* needle;
  };
  const std::vector<Case> cases = {
      {"model.lm.max_positions", 0, "lm.max_positions 0 must be positive"},
      {"model.lm.max_positions", -3, "lm.max_positions -3"},
      {"model.lm.rope_theta", 0, "lm.rope_theta 0"},
      {"model.lm.rms_eps", -1, "lm.rms_eps -1"},
      {"tau_ns", INT64_MAX, "tau_ns 9223372036854775807"},
      {"image_size", -64, "image_size -64"},
      {"model.image_token_id", -7, "image_token_id -7"},
      {"model.pad_id", 100000, "pad_id 100000"},
      {"model.lm.hidden", 3e9, "model.lm.hidden: an integer"},
      {"model.lm.hidden", "wide", "model.lm.hidden: an integer"},
      {"model.vision", "v", "model.vision: an object"},
      {"vocab", "x", "vocab: an object"},
      {"true_timestamps", "yes", "true_timestamps: true or false"},
  };
  for (const auto& c : cases) {
    const std::string run = run_with("badcfg", c.field, c.value);
    auto r = owl(label_cmd(run, at("badcfg.mcap")));
    EXPECT_EQ(r.rc, 1) << c.field << ": " << r.out;
    EXPECT_NE(r.out.find(run + "/config.json: "), std::string::npos) << c.field << ": " << r.out;
    EXPECT_NE(r.out.find(c.needle), std::string::npos) << c.field << ": " << r.out;
  }
  // truncated: named for label and for --resume
  const std::string run = copy_of("run", "truncated_cfg");
  write(fs::path(run) / "config.json", bytes(fs::path(run) / "config.json").substr(0, 200));
  for (const std::string& cmd :
       {label_cmd(run, at("badcfg.mcap")), "idm train " + at("fsl") + " -o " + run + " --resume --no-progress"}) {
    auto r = owl(cmd);
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_NE(r.out.find(run + "/config.json: not valid JSON"), std::string::npos) << r.out;
  }
  EXPECT_FALSE(fs::exists(root() / "badcfg.mcap"));
}

// Item 23: a safetensors __metadata__ that is not an object is named, not a JSON iterator error.
TEST_F(IdmCliReliability, SafetensorsMetadataThatIsNotAnObjectIsNamed) {
  const std::string run = copy_of("run", "meta");
  fs::remove(fs::path(run) / "checksums.json");
  const std::string b = bytes(fs::path(run) / "model.safetensors");
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= uint64_t(uint8_t(b[size_t(i)])) << (8 * i);
  json h = json::parse(b.substr(8, n));
  h["__metadata__"] = "not an object";
  std::string hs = h.dump();
  while (hs.size() % 8) hs.push_back(' ');
  std::string len(8, '\0');
  for (int i = 0; i < 8; ++i) len[size_t(i)] = char((hs.size() >> (8 * i)) & 0xff);
  write(fs::path(run) / "model.safetensors", len + hs + b.substr(8 + n));
  auto r = owl(label_cmd(run, at("meta.mcap")));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(run + "/model.safetensors: not a valid safetensors file: __metadata__ is string"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("invalid_iterator"), std::string::npos) << r.out;
}

// Item 23: token ids outside the vocabulary and an episode index past episodes.jsonl are named in the dataset.
TEST_F(IdmCliReliability, TrainNamesBadTokenIdsAndEpisodes) {
  const std::string tok = copy_of("fsl", "fsl_tokens");
  std::string npy = bytes(fs::path(tok) / "tokens.npy");
  const size_t header = 10 + (uint8_t(npy[8]) | (size_t(uint8_t(npy[9])) << 8));
  const int32_t bad = 100000;
  for (size_t row = 0; row < 64; ++row)  // position 5 of every row (at most 64): any sampled row has it
    if (header + (row * 256 + 5) * 4 + 4 <= npy.size()) std::memcpy(&npy[header + (row * 256 + 5) * 4], &bad, 4);
  write(fs::path(tok) / "tokens.npy", npy);
  auto r = owl("idm train " + tok + " -o " + at("tok_run") + " --config " + at("micro.json") +
               " --steps 1 --threads 1 --no-progress");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(tok + "/tokens.npy: row "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("position 5: token id 100000 is outside the vocabulary"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("index out of range in self"), std::string::npos) << r.out;

  const std::string ep = copy_of("fsl", "fsl_episode");
  std::ifstream in(fs::path(ep) / "sequences.jsonl");
  std::string line, text;
  for (bool first = true; std::getline(in, line); first = false) {
    json l = json::parse(line);
    if (first) l["episode"] = 4000000000u;
    text += l.dump() + "\n";
  }
  in.close();
  write(fs::path(ep) / "sequences.jsonl", text);
  r = owl("idm train " + ep + " -o " + at("ep_run") + " --config " + at("micro.json") +
          " --steps 1 --threads 1 --no-progress");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(ep + "/sequences.jsonl:1: episode 4000000000 is not in episodes.jsonl"), std::string::npos)
      << r.out;
}

// Issue 27 item 5: --device cuda on a CPU-only libtorch (and a device torch does not know) is one line, no
// backtrace, exit 1, before any work.
TEST_F(IdmCliReliability, AnUnavailableDeviceIsOneLine) {
  for (const std::string& cmd :
       {"idm train " + at("fsl") + " -o " + at("cuda_run") + " --steps 1 --device cuda --no-progress",
        label_cmd(at("run"), at("cuda_out.mcap"), "--device cuda"),
        label_cmd(at("run"), at("gpu_out.mcap"), "--device gpu")}) {
    auto r = owl(cmd);
    EXPECT_EQ(r.rc, 1) << cmd << "\n" << r.out;
    EXPECT_EQ(lines(r.out), 1u) << cmd << "\n" << r.out;
    EXPECT_EQ(r.out.find("Exception raised from"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("--device"), std::string::npos) << r.out;
  }
  EXPECT_FALSE(fs::exists(root() / "cuda_run"));
}

// Issue 27 item 5: --trace writes NAME.trace.txt beside NAME.mcap, as the help says; the metadata records how
// the labels were decoded.
TEST_F(IdmCliReliability, TraceFileIsWhereTheHelpSaysAndDecodingIsRecorded) {
  const fs::path dir = root() / "trace";
  fs::remove_all(dir);
  auto help = owl("idm label --help");
  EXPECT_NE(help.out.find("NAME.trace.txt beside each output NAME.mcap"), std::string::npos) << help.out;
  auto r = owl(label_cmd(at("run"), (dir / "x.mcap").string(), "--trace --unconstrained"));
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(fs::exists(dir / "x.trace.txt"));
  auto info = owl("mcap info " + (dir / "x.mcap").string());
  auto meta = owl("mcap cat " + (dir / "x.mcap").string() + " --metadata");
  const std::string all = info.out + meta.out + bytes(dir / "x.mcap");
  EXPECT_NE(all.find("constrained_decoding"), std::string::npos);
}

// Issue 25 item 3: bf16 autocast (the default where the CPU multiplies bf16 natively) follows the fp32 loss
// curve on real data: 20 steps of the same run, each step's training loss within 2 % of fp32's.
TEST_F(IdmCliReliability, Bf16LossCurveFollowsFp32) {
  std::map<std::string, std::vector<double>> losses;
  for (const std::string p : {"fp32", "bf16"}) {
    const fs::path run = root() / ("precision_" + p);
    fs::remove_all(run);
    auto r = owl("idm train " + at("fsl") + " -o " + run.string() + " --config " + at("micro.json") +
                 " --steps 20 --micro-batch 1 --threads 2 --no-progress --precision " + p);
    ASSERT_EQ(r.rc, 0) << r.out;
    std::ifstream m(run / "metrics.jsonl");
    for (std::string line; std::getline(m, line);) {
      auto j = json::parse(line);
      if (!j.contains("split")) losses[p].push_back(j["loss"].get<double>());
    }
    EXPECT_EQ(json::parse(std::ifstream(run / "config.json"))["precision"], p);
  }
  ASSERT_EQ(losses["fp32"].size(), 20u);
  ASSERT_EQ(losses["bf16"].size(), 20u);
  EXPECT_LT(losses["fp32"].back(), losses["fp32"].front());  // it learns at all
  for (size_t i = 0; i < 20; ++i)
    EXPECT_NEAR(losses["bf16"][i], losses["fp32"][i], 0.02 * losses["fp32"][i]) << "step " << i + 1;
}

// Issue 25 item 6: without --model, owl idm label uses $D2E_IDM_MODEL (else the shipped model), and says
// which model it looked for when there is none; --precision picks bf16 or fp32 labeling.
// The shipped model is blind: a mouse event's ten <pad> deltas go to the model in one call
// (InferenceModel::append_each) unless --sequential-deltas, and both write the same actions, greedy and mean, on a real
// recording's first 2 s.
TEST_F(IdmCliReliability, BlindDeltasInOneCallLabelAsOneByOne) {
  const fs::path shipped = fs::path(D2E_SOURCE_DIR) / "models" / "generalist-idm";
  if (!fs::exists(shipped / "config.json")) GTEST_SKIP() << "no shipped model in " << shipped;
  for (const char* deltas : {"greedy", "mean"}) {
    std::string actions[2];
    for (int seq = 0; seq < 2; ++seq) {
      const std::string out = (root() / ("blind-" + std::string(deltas) + std::to_string(seq) + ".mcap")).string();
      fs::remove(out);
      auto r = owl("idm label " + video() + " --model " + shipped.string() + " -o " + out +
                   " -q --threads 1 --max-duration 2 --mouse-deltas " + deltas + (seq ? " --sequential-deltas" : ""));
      ASSERT_EQ(r.rc, 0) << r.out;
      actions[seq] = owl("mcap cat " + out + " --topics mouse/raw keyboard --no-pretty").out;
      if (seq) EXPECT_NE(bytes(out).find("batch_blind_deltas"), std::string::npos) << "the metadata says so";
    }
    EXPECT_GT(std::count(actions[0].begin(), actions[0].end(), '\n'), 5) << deltas << ": the model acts here";
    EXPECT_EQ(actions[0], actions[1]) << deltas;
  }
}

TEST_F(IdmCliReliability, LabelWithoutModelUsesTheDefaultModel) {
  const std::string out = (root() / "default-model.mcap").string();
  fs::remove(out);
  const std::string cmd = "idm label " + video() + " -o " + out + " -q --threads 1 --max-duration 0.1";
  auto r = d2e_test::run_program("env D2E_IDM_MODEL=" + at("run") + " " + d2e_test::owl_program() + " " + cmd +
                                 " 2>&1");
  ASSERT_EQ(r.rc, 0) << r.out;
  ASSERT_TRUE(fs::exists(out));
  EXPECT_NE(bytes(out).find(at("run")), std::string::npos) << "the label file names the model it used";
  r = d2e_test::run_program("env D2E_IDM_MODEL=" + at("no-such-run") + " " + d2e_test::owl_program() + " " + cmd +
                            " --overwrite 2>&1");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("no-such-run"), std::string::npos) << r.out;
  // neither: the shipped model when the tree has one (its labels name it), else an error that says where it looked
  const fs::path shipped = fs::path(D2E_SOURCE_DIR) / "models" / "generalist-idm";
  fs::remove(out);
  r = d2e_test::run_program("env -u D2E_IDM_MODEL " + d2e_test::owl_program() + " " + cmd + " 2>&1");
  if (fs::exists(shipped / "config.json")) {
    ASSERT_EQ(r.rc, 0) << r.out;
    EXPECT_NE(bytes(out).find("generalist-idm"), std::string::npos) << "the labels name the shipped model";
  } else {
    EXPECT_NE(r.rc, 0);
    EXPECT_NE(r.out.find("generalist-idm"), std::string::npos) << r.out;
  }
  // the help says what the default is
  r = owl("idm label --help");
  EXPECT_NE(r.out.find("generalist-idm"), std::string::npos) << r.out;
  // --precision: both label, a bad value is a usage error
  for (const char* p : {"fp32", "bf16"}) {
    fs::remove(out);
    EXPECT_EQ(owl(label_cmd(at("run"), out, std::string("--precision ") + p)).rc, 0) << p;
  }
  EXPECT_EQ(owl(label_cmd(at("run"), out, "--precision fp8 --overwrite")).rc, 2);
}
