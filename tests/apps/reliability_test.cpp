// Reliability of the owl commands (issue 14, part 2):
//  - an output that is an input under another name (./, .., symlink, hard link, the video an
//    input recording references) is refused with exit 1 and the input is left intact;
//  - one exit-code contract for every subcommand: 0 ok, 1 bad input, 2 bad usage;
//  - no leftovers after failures, sizes checked, FFmpeg silent, non-UTF-8 paths in JSON,
//    unwritable outputs found before the work.
#include "run_program.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <tuple>
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

const std::string kReal = std::string(D2E_SHARED_DIR) + "/testdata/owamcap/";

struct Result {
  int rc = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

class Reliability : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("d2e_rel_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "a");
    fs::copy_file(kReal + "0.5.1.mcap", dir_ / "a" / "x.mcap");
    fs::copy_file(kReal + "0.5.1.mkv", dir_ / "a" / "x.mkv");
    mcap_ = slurp(dir_ / "a" / "x.mcap");
    mkv_ = slurp(dir_ / "a" / "x.mkv");
  }
  void TearDown() override { fs::remove_all(dir_); }

  // owl ARGS run in the test folder (relative paths are spelled from there).
  Result owl(const std::string& args) {
    Result r;
    const std::string errf = (dir_ / "stderr.txt").string();
    auto res = d2e_test::run_program("cd '" + dir_.string() + "' && " + d2e_test::owl_program() + " " + args + " 2>'" +
                                     errf + "'");
    r.rc = res.rc;
    r.out = std::move(res.out);
    r.err = slurp(errf);
    return r;
  }
  void expect_inputs_intact() {
    EXPECT_TRUE(slurp(dir_ / "a" / "x.mcap") == mcap_) << "the recording was changed";
    EXPECT_TRUE(slurp(dir_ / "a" / "x.mkv") == mkv_) << "the video was changed";
  }
  void expect_refused(const std::string& args) {
    SCOPED_TRACE(args);
    auto r = owl(args);
    EXPECT_EQ(r.rc, 1) << r.out << r.err;
    EXPECT_NE(r.err.find("same file"), std::string::npos) << r.err;
    expect_inputs_intact();
  }
  fs::path dir_;
  std::string mcap_, mkv_;
};

}  // namespace

TEST_F(Reliability, SameFileUnderAnotherNameIsRefusedByEveryWritingCommand) {
  // the real recording references 0.5.1.mkv: name the copy's video like that too
  fs::rename(dir_ / "a" / "x.mkv", dir_ / "a" / "0.5.1.mkv");
  fs::rename(dir_ / "a" / "x.mcap", dir_ / "a" / "0.5.1.mcap");
  fs::create_symlink("0.5.1.mcap", dir_ / "a" / "x.mcap");
  fs::create_symlink("0.5.1.mkv", dir_ / "a" / "x.mkv");
  fs::create_hard_link(dir_ / "a" / "0.5.1.mkv", dir_ / "hard.mkv");
  const std::string range = " --mcap-start 0.5 --mcap-end 2.5";
  // trim: the same .mcap through ./ and ..; an output whose .mkv is the input's video
  expect_refused("mcap trim a/0.5.1.mcap a/./0.5.1.mcap" + range);
  expect_refused("mcap trim a/0.5.1.mcap ./a/../a/0.5.1.mcap" + range);
  expect_refused("mcap trim a/0.5.1.mcap a/x.mcap" + range);  // a symlink to the input
  fs::create_directories(dir_ / "b");
  fs::create_symlink(dir_ / "a" / "0.5.1.mkv", dir_ / "b" / "cut.mkv");
  expect_refused("mcap trim a/0.5.1.mcap b/cut.mcap" + range);  // b/cut.mkv is the input video
  EXPECT_FALSE(fs::exists(dir_ / "b" / "cut.mcap"));
  // transcode / vfr-to-cfr: ./, a symlink, a hard link
  expect_refused("video transcode -q a/0.5.1.mkv ./a/0.5.1.mkv");
  expect_refused("video transcode -q a/0.5.1.mkv a/x.mkv");
  expect_refused("video transcode -q a/0.5.1.mkv hard.mkv");
  expect_refused("video vfr-to-cfr -q a/0.5.1.mkv -o ./a/0.5.1.mkv");
  // subtitle: over the recording, or over the video it references
  expect_refused("mcap subtitle a/0.5.1.mcap -o a/0.5.1.mcap");
  expect_refused("mcap subtitle a/0.5.1.mcap -o a/./0.5.1.mkv");
  expect_refused("mcap subtitle a/0.5.1.mcap -o hard.mkv -f ass");
  // recover
  expect_refused("mcap recover a/0.5.1.mcap a/../a/0.5.1.mcap");
  // in-place rewriters: one file given twice
  expect_refused("mcap rename-uri a/0.5.1.mcap ./a/0.5.1.mcap --uri other.mkv");
  expect_refused("mcap sanitize a/0.5.1.mcap a/x.mcap --auto-detect-window");
  expect_refused("mcap migrate --force a/0.5.1.mcap ./a/0.5.1.mcap");
  EXPECT_FALSE(fs::exists(dir_ / "a" / "0.5.1.mcap.backup"));
  // data events / merge / fsl: the output folder is an input
  expect_refused("data events a -o ./a");
  auto r = owl("data events a/0.5.1.mcap -o ev -j 1");
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::string meta = slurp(dir_ / "ev" / "meta.json");
  expect_refused("data merge ev -o ./ev");
  expect_refused("data fsl ev -o ev/../ev --seq-len 2048");
  expect_refused("data fsl ev -o ./ev --seq-len 2048");
  EXPECT_EQ(slurp(dir_ / "ev" / "meta.json"), meta) << "the event dataset was changed";
  // a distinct output still works
  r = owl("mcap subtitle a/0.5.1.mcap -o subs.srt");
  EXPECT_EQ(r.rc, 0) << r.err;
}

// Every subcommand: bad usage (unknown option, missing argument, bad value) is 2; a missing
// input file is 1, with its name in the output. All invocations run at once (owl's start-up
// dominates each).
TEST_F(Reliability, ExitCodesOfEverySubcommand) {
  const std::string m = "/no/such/dir/x.mcap", v = "/no/such/dir/v.mkv";
  struct Case {
    std::string cmd;
    int want;
  };
  std::vector<Case> cases;
  // (subcommand, arguments naming a missing input; "" = takes no input file, whether the input
  // argument is required)
  const std::vector<std::tuple<std::string, std::string, bool>> commands = {
      {"mcap info", m, true},
      {"mcap cat", m, true},
      {"mcap doctor", m, true},
      {"mcap recover", m + " out.mcap", true},
      {"mcap migrate", m, true},
      {"mcap rename-uri", m + " --uri a.mkv", true},
      {"mcap sanitize", m + " --keep-window x", true},
      {"mcap trim", m + " out.mcap --mcap-start 0 --mcap-end 1", true},
      {"mcap subtitle", m, true},
      {"messages list", "", false},
      {"messages show", "", true},
      {"messages validate", m, false},  // no FILE: validates the type registry
      {"video probe", v, true},
      {"video transcode", v + " out.mkv", true},
      {"video vfr-to-cfr", v, true},
      {"data events", m + " -o ev", true},
      {"data merge", "/no/such/dir/ev -o merged", true},
      {"data fsl", "/no/such/dir/ev -o fsl", true},
      {"data inspect", "/no/such/dir/fsl", true},
      {"data synth", "", false},
      {"data vocab", "", false},
      {"convert vpt", "/no/such/dir/a.jsonl -o out", true},
      {"convert csgo", "/no/such/dir/a.hdf5 -o out", true},
      {"idm baseline noop", m + " -o out.mcap", true},
      {"idm baseline motion", m + " -o out.mcap --fit " + m, true},
  };
  for (const auto& [cmd, missing, required] : commands) {
    cases.push_back({cmd + " --no-such-option", 2});
    if (required) cases.push_back({cmd, 2});
    if (!missing.empty()) cases.push_back({cmd + " " + missing, 1});
  }
  // bad values are usage errors
  for (const char* bad : {"video transcode a/x.mkv o.mkv -W 3 -H 3", "video transcode a/x.mkv o.mkv -W -5",
                          "video transcode a/x.mkv o.mkv -W -1 -H -1", "video transcode a/x.mkv o.mkv -W abc",
                          "mcap cat a/x.mcap --bogus", "data fsl a -o b --seq-len 0", "", "no-such-group"})
    cases.push_back({bad, 2});
  cases.push_back({"--version", 0});
  std::string script = "cd '" + dir_.string() + "'\n";
  for (size_t i = 0; i < cases.size(); ++i)
    script += "(" + d2e_test::owl_program() + " " + cases[i].cmd + " > out" + std::to_string(i) +
              " 2>&1; echo $? > rc" + std::to_string(i) + ") &\n";
  script += "wait\n";
  std::ofstream(dir_ / "run.sh") << script;
  ASSERT_EQ(d2e_test::run_program("bash '" + (dir_ / "run.sh").string() + "'").rc, 0);
  for (size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE("owl " + cases[i].cmd);
    const std::string out = slurp(dir_ / ("out" + std::to_string(i)));
    EXPECT_EQ(std::atoi(slurp(dir_ / ("rc" + std::to_string(i))).c_str()), cases[i].want) << out;
    if (cases[i].want == 1) {
      EXPECT_NE(out.find("/no/such/dir/"), std::string::npos) << out;
    }
  }
  EXPECT_FALSE(fs::exists(dir_ / "o.mkv"));
}

TEST_F(Reliability, TranscodeSizesAreCheckedAndKeptExactly) {
  auto r = owl("video transcode -q a/x.mkv o.mkv -W 4 -H 6 --preset ultrafast");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find(", 4x6,"), std::string::npos) << r.out;
}

TEST_F(Reliability, SubtitleLeavesNoTemporaryFileWhenItCannotWrite) {
  fs::create_directories(dir_ / "taken.ass");  // the output name is a folder: the final rename fails
  auto r = owl("mcap subtitle a/x.mcap -o taken.ass");
  EXPECT_EQ(r.rc, 1) << r.out << r.err;
  EXPECT_NE(r.err.find("taken.ass"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir_ / "taken.ass.tmp"));
}

TEST_F(Reliability, FfmpegStaysSilentAndDamageIsReportedByName) {
  // a video cut in half: FFmpeg's demuxer and decoder complain; owl says it once, with the file
  const std::string half = mkv_.substr(0, mkv_.size() / 2);
  std::ofstream(dir_ / "half.mkv", std::ios::binary) << half;
  auto r = owl("video probe half.mkv");
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.err.find(" @ 0x"), std::string::npos) << "FFmpeg log lines on stderr:\n" << r.err;
  std::ofstream(dir_ / "junk.mkv", std::ios::binary) << mkv_.substr(0, 4000) << std::string(20000, '\x5a');
  r = owl("video transcode -q junk.mkv o.mkv");
  EXPECT_EQ(r.err.find(" @ 0x"), std::string::npos) << "FFmpeg log lines on stderr:\n" << r.err;
}

TEST_F(Reliability, ProbeJsonOfANonUtf8Path) {
  const std::string name = "caf\xe9.mkv";  // Latin-1 e-acute: not UTF-8
  fs::copy_file(dir_ / "a" / "x.mkv", dir_ / name);
  auto r = owl("video probe --json '" + name + "'");
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("\"path\": \"caf\xEF\xBF\xBD.mkv\""), std::string::npos) << r.out;  // U+FFFD
  EXPECT_EQ(r.err, "");
}

TEST_F(Reliability, FslFindsAnUnwritableOutputBeforeTheWork) {
  auto r = owl("data synth -n 2000 --per-episode 1000 -o ev.jsonl");
  ASSERT_EQ(r.rc, 0) << r.err;
  std::ofstream(dir_ / "file") << "x";
  r = owl("data fsl ev.jsonl -o file/out --seq-len 512");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("file/out: cannot create the output directory"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("reading events"), std::string::npos) << "checked before reading: " << r.err;
}
