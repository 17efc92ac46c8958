// owl corpus check and owl corpus validate as a user runs them, on files made here: a corpus folder holding a
// real OWA recording (the shared 0.5.1.mcap + .mkv) whose video is then cut short, and profiles with values out
// of range.
#include "run_program.hpp"
#include "temp_folder.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

using d2e_test::run_owl;
namespace fs = std::filesystem;

namespace {

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

std::string shared_dir() {
  const char* env = std::getenv("D2E_SHARED_DIR");
  return std::string(env && *env ? env : D2E_SHARED_DIR) + "/testdata/owamcap";
}

}  // namespace

// Issue 28 item 19: a .mkv cut in half decodes without error up to the cut, so the check passed it ("ok | 127
// frames") while the screen messages reference frames past the cut; now `readable` fails, naming the video and
// how many frames decode.
TEST(CorpusCli, CheckFailsAnEpisodeWhoseVideoIsCutShort) {
  const fs::path dir = d2e::testing::process_temp_folder("d2e_corpus_cli") / "corpus";
  fs::create_directories(dir);
  for (const char* ext : {".mcap", ".mkv"}) {
    fs::copy_file(shared_dir() + "/0.5.1" + ext, dir / (std::string("ep") + ext), fs::copy_options::overwrite_existing);
    fs::permissions(dir / (std::string("ep") + ext), fs::perms::owner_write, fs::perm_options::add);
  }
  // The recording's own rate (17 screen messages in 2.4 s); every frame may repeat (it is mostly still).
  std::ofstream(dir / "manifest.json") << R"({"d2e_corpus": 1,
    "profiles": {"g": {"kind": "keyboard", "fps": 5, "max_repeated": 1}},
    "episodes": [{"id": "ep", "status": "ok", "game": "g", "seconds": 0, "key_presses": 1,
                  "files": {"mcap": "ep.mcap", "mkv": "ep.mkv"}}]})";
  auto r = run_owl("corpus check " + dir.string());
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(contains(r.out, "ep: ok | 2.4 s, 17 frames")) << r.out;

  const fs::path mkv = dir / "ep.mkv";
  fs::resize_file(mkv, fs::file_size(mkv) / 2);
  r = run_owl("corpus check " + dir.string());
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_TRUE(contains(r.out, "ep: FAILED")) << r.out;
  EXPECT_TRUE(contains(r.out, "readable: " + mkv.string() + ": ")) << r.out;
  EXPECT_TRUE(contains(r.out, "of the 17 screen messages reference frames after that")) << r.out;
  EXPECT_TRUE(contains(r.out, "the video is cut short or damaged")) << r.out;
  EXPECT_TRUE(contains(r.out, "1 episode(s) not usable")) << r.out;
}

// Issue 28 item 20: a profile value out of range is bad input (exit 1) naming the file and the field, not wrapped
// into range: window [4294967936, 480] validated as 640x480.
TEST(CorpusCli, ValidateRejectsOutOfRangeProfileValues) {
  const fs::path dir = d2e::testing::process_temp_folder("d2e_corpus_cli") / "profiles";
  fs::create_directories(dir);
  auto profile = [&](const std::string& name, const std::string& window, const std::string& extra) {
    const fs::path p = dir / (name + ".json");
    std::ofstream(p) << R"({"name": ")" << name
                     << R"(", "kind": "cursor", "package": "toy", "command": ["toy"], "window": )" << window
                     << R"(, "mouse": {"mode": "absolute")" << extra << "}}";
    return p.string();
  };
  const std::string good = profile("good", "[640, 480]", "");
  EXPECT_EQ(run_owl("corpus validate " + good).rc, 0);
  struct Case {
    std::string file, expect;
  };
  const Case cases[] = {
      {profile("wide", "[4294967936, 480]", ""), "wide.json: window: 4294967936x480: need even sizes"},
      {profile("huge", "[18446744073709551615, 480]", ""), "huge.json: window: 18446744073709551615x480"},
      {profile("region", "[640, 480]", R"(, "region": [4294967296, 0, 100, 100])"),
       "region.json: mouse.region: [4294967296,0,100,100] must be a non-empty rectangle inside the 640x480 window"},
  };
  for (const auto& c : cases) {
    auto r = run_owl("corpus validate " + c.file);
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_TRUE(contains(r.out, c.expect)) << r.out;
  }
}
