// `owl data fsl` output safety (issue 14, item 2) and the fast JSONL event reader:
//  - a full disk (a small tmpfs this test mounts when run as root; skipped otherwise) gives
//    exit 1 with "No space left", never SIGBUS, and leaves no temporary files;
//  - 8 parallel runs with the same -o all succeed, leave no temporaries, and the result equals
//    a single run's output;
//  - the reader's fast path gives the same events and errors as the general JSON parser.
#include "data/errors.hpp"
#include "data/event.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace d2e;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

fs::path fresh_dir(const std::string& name) {
  fs::path p = fs::path(D2E_BINARY_DIR) / "test-output" / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// Names in dir (not recursive) that look like temporaries.
std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> out;
  for (auto& e : fs::directory_iterator(dir)) {
    std::string n = e.path().filename().string();
    if (n.find(".tmp") != std::string::npos || n.find(".write-test") != std::string::npos) out.push_back(n);
  }
  return out;
}

const char* kFiles[] = {"tokens.npy",     "attention_mask.npy", "sequences.jsonl",
                        "episodes.jsonl", "vocab.json",         "meta.json"};

std::vector<data::Episode> parse(const std::string& text) {
  std::istringstream in(text);
  return data::parse_events_jsonl(in, "t.jsonl");
}

std::string parse_error(const std::string& text) {
  try {
    parse(text);
  } catch (const data::InvalidInputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(FslOutput, FullDiskIsAnErrorWithoutLeftovers) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to mount a small tmpfs";
  fs::path d = fresh_dir("fsl_full_disk");
  auto r = d2e_test::run_owl("data synth -n 30000 --per-episode 8000 -o " + (d / "events.jsonl").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  fs::path mnt = d / "small";
  fs::create_directories(mnt);
  if (std::system(("mount -t tmpfs -o size=2m tmpfs " + mnt.string() + " 2>/dev/null").c_str()) != 0)
    GTEST_SKIP() << "cannot mount a tmpfs here (no CAP_SYS_ADMIN?)";
  struct Unmount {
    fs::path p;
    ~Unmount() { std::system(("umount " + p.string()).c_str()); }
  } unmount{mnt};
  fs::path out = mnt / "out";
  r = d2e_test::run_owl("data fsl " + (d / "events.jsonl").string() + " -o " + out.string() + " --seq-len 4096 -j 2");
  EXPECT_EQ(r.rc, 1) << r.out;  // not -1 (killed by SIGBUS)
  EXPECT_NE(r.out.find("No space left"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tokens.npy"), std::string::npos) << r.out;
  ASSERT_TRUE(fs::is_directory(out));
  EXPECT_TRUE(temporaries(out).empty()) << temporaries(out).front();
  EXPECT_FALSE(fs::exists(out / "meta.json"));
  // Room for the arrays but not for everything: still exit 1 and no temporaries.
  fs::remove_all(out);
  r = d2e_test::run_owl("data fsl " + (d / "events.jsonl").string() + " -o " + out.string() +
                        " --seq-len 64 --image-tokens 1 -j 1");
  if (r.rc != 0) {
    EXPECT_EQ(r.rc, 1) << r.out;
    EXPECT_NE(r.out.find("No space left"), std::string::npos) << r.out;
    EXPECT_TRUE(temporaries(out).empty()) << temporaries(out).front();
    EXPECT_FALSE(fs::exists(out / "meta.json"));
  }
}

TEST(FslOutput, ParallelRunsWithTheSameOutputDoNotCollide) {
  fs::path d = fresh_dir("fsl_parallel");
  auto r = d2e_test::run_owl("data synth -n 20000 --per-episode 6000 -o " + (d / "events.jsonl").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  std::string args = "data fsl " + (d / "events.jsonl").string() + " --seq-len 2048 -j 1 -o ";
  r = d2e_test::run_owl(args + (d / "single").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  // 8 at once into one directory; each writes its exit status to its own file.
  std::string cmd;
  for (int i = 0; i < 8; ++i)
    cmd += "( " + d2e_test::owl_program() + " " + args + (d / "shared").string() + " >" +
           (d / ("log" + std::to_string(i))).string() + " 2>&1; echo $? >" + (d / ("rc" + std::to_string(i))).string() +
           " ) & ";
  cmd += "wait";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  for (int i = 0; i < 8; ++i) {
    std::string rc = slurp(d / ("rc" + std::to_string(i)));
    EXPECT_EQ(rc, "0\n") << "run " << i << ": " << slurp(d / ("log" + std::to_string(i)));
  }
  EXPECT_TRUE(temporaries(d / "shared").empty()) << temporaries(d / "shared").front();
  for (const char* f : kFiles) EXPECT_EQ(slurp(d / "shared" / f), slurp(d / "single" / f)) << f;
}

TEST(FslOutput, FastReaderMatchesTheGeneralParser) {
  // Lines the fast path takes, and lines it leaves to nlohmann::json (escapes, non-ASCII,
  // nested media_ref, aliases, odd spacing, CRLF, no final newline, int64 extremes).
  std::string text =
      "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":65,\"event_type\":\"press\"}\n"
      "  { \"episode\" : \"a\" , \"topic\":\"mouse/raw\", \"timestamp\":7,\"last_x\":-3,\"last_y\":4 }\r\n"
      "\n# comment\n"
      "{\"episode\":\"a\\u00e9\",\"topic\":\"screen\",\"timestamp_ns\":9,\"uri\":\"v\\\"1.mkv\",\"pts_ns\":0}\n"
      "{\"episode\":\"a\",\"topic\":\"screen\",\"timestamp_ns\":-9223372036854775808,"
      "\"media_ref\":{\"uri\":\"x.mkv\",\"pts_ns\":9223372036854775807}}\n"
      "{\"episode\":\"a\",\"topic\":\"screen\",\"timestamp_ns\":11,\"uri\":\"x.mkv\",\"pts_ns\":3,\"extra\":[1,{}]}\n"
      "{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":12,\"dx\":1,\"dy\":2,\"button_flags\":1024,"
      "\"button_data\":65416,\"other\":\"\xc3\xa9\"}\n"
      "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":13,\"vk\":66,\"event_type\":\"release\"}";
  auto eps = parse(text);
  ASSERT_EQ(eps.size(), 2u);
  EXPECT_EQ(eps[0].path, "a");
  EXPECT_EQ(eps[1].path, "a\xc3\xa9");
  ASSERT_EQ(eps[0].events.size(), 6u);
  const auto& e = eps[0].events;
  EXPECT_EQ(e[0], data::Event::screen(INT64_MIN, 0, INT64_MAX));  // sorted by time
  EXPECT_EQ(e[1], data::Event::keyboard(5, 65, data::KeyAction::Press));
  EXPECT_EQ(e[2], data::Event::mouse(7, -3, 4));
  EXPECT_EQ(e[3], data::Event::screen(11, 0, 3));
  EXPECT_EQ(e[4], data::Event::mouse(12, 1, 2, 1024, 65416));
  EXPECT_EQ(e[5], data::Event::keyboard(13, 66, data::KeyAction::Release));
  EXPECT_EQ(eps[0].uris, std::vector<std::string>{"x.mkv"});
  EXPECT_EQ(eps[1].uris, std::vector<std::string>{"v\"1.mkv"});

  // Errors name the line, whichever path saw it first.
  const std::string ok =
      "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":65,\"event_type\":\"press\"}\n";
  auto err = parse_error(
      ok +
      "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":4294967296,\"event_type\":\"press\"}\n");
  EXPECT_NE(err.find("t.jsonl:2: field \"vk\" = 4294967296 is out of range"), std::string::npos) << err;
  err = parse_error(ok + ok + "{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":5,\"dx\":1.5,\"dy\":0}\n");
  EXPECT_NE(err.find("t.jsonl:3: field \"dx\" must be an integer"), std::string::npos) << err;
  err = parse_error(
      ok + "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":65,\"event_type\":\"press\"} x");
  EXPECT_NE(err.find("t.jsonl:2: not valid JSON"), std::string::npos) << err;
  err = parse_error(ok +
                    "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":65,\"event_type\":\"tap\"}\n");
  EXPECT_NE(err.find("t.jsonl:2: keyboard field \"event_type\""), std::string::npos) << err;
  err = parse_error(ok + "{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":5,\"dx\":1}\n");
  EXPECT_NE(err.find("t.jsonl:2: missing integer field \"dy\""), std::string::npos) << err;
  err = parse_error(ok + "{\"episode\":\"a\",\"topic\":\"gamepad\",\"timestamp_ns\":5}\n");
  EXPECT_NE(err.find("t.jsonl:2: unsupported topic \"gamepad\""), std::string::npos) << err;
  err = parse_error(
      ok + "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":05,\"vk\":65,\"event_type\":\"press\"}\n");
  EXPECT_NE(err.find("t.jsonl:2: not valid JSON"), std::string::npos) << err;
  // A duplicate key is the general parser's business (last one wins there).
  auto dup = parse(
      "{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":65,\"vk\":70,\"event_type\":\"press\"}\n");
  ASSERT_EQ(dup.size(), 1u);
  EXPECT_EQ(dup[0].events.at(0).vk, 70u);
}
