// The owl program itself: --help everywhere, exit codes (0 ok, 1 bad input,
// 2 bad usage), errors on stderr naming the file, and the commands' output.
#include "../mcap/test_files.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <sstream>

using namespace d2e;

namespace {

struct Run {
  int rc;
  std::string out, err;
};

Run owl(const std::string& args) {
  mcap_test::TempDir d;
  std::string errf = d.file("stderr");
  std::string cmd = std::string(D2E_BINARY_DIR) + "/apps/owl/owl " + args + " 2>" + errf;
  auto res = d2e_test::run_program(cmd);
  Run r;
  r.rc = res.rc;
  r.out = std::move(res.out);
  auto e = mcap_test::read_bytes(errf);
  r.err.assign(e.begin(), e.end());
  return r;
}

const std::string kReal = std::string(D2E_SHARED_DIR) + "/testdata/owamcap/";

TEST(OwlCli, HelpOnEveryCommand) {
  for (auto cmd : {"", "mcap", "mcap info", "mcap cat", "mcap doctor", "mcap recover"}) {
    auto r = owl(std::string(cmd) + " --help");
    EXPECT_EQ(r.rc, 0) << cmd << r.err;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << cmd;
  }
}

TEST(OwlCli, EachGroupsDescriptionNamesWhatItsSubcommandsDo) {
  // `owl sim --help` described the group as "render, scripted-expert demos, policy evaluation"
  // while it also trains (issue 27 item 5).
  auto r = owl("--help");
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto line = r.out.substr(r.out.find("\n  sim "), 120);
  for (auto word : {"list", "render", "demos", "training", "evaluation"})
    EXPECT_NE(line.find(word), std::string::npos) << word << " in: " << line;
}

TEST(OwlCli, ExitCodes) {
  EXPECT_EQ(owl("").rc, 2);
  EXPECT_EQ(owl("mcap info").rc, 2);             // missing FILE
  EXPECT_EQ(owl("mcap cat --bogus x").rc, 2);    // unknown option
  auto r = owl("mcap info /no/such/file.mcap");  // bad input
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("/no/such/file.mcap"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
  r = owl("mcap cat " + std::string(D2E_SOURCE_DIR) + "/README.md");
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("not an MCAP file"), std::string::npos) << r.err;
}

TEST(OwlCli, InfoCatDoctorOnRealRecordings) {
  auto r = owl("mcap info " + kReal + "0.4.2.mcap " + kReal + "0.5.1.mcap");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("profile:     owa"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("desktop/ScreenCaptured"), std::string::npos);
  r = owl("mcap cat --json --topics keyboard " + kReal + "0.5.1.mcap");
  ASSERT_EQ(r.rc, 0) << r.err;
  std::istringstream in(r.out);
  int n = 0;
  uint64_t last = 0;
  for (std::string line; std::getline(in, line); ++n) {
    auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["topic"], "keyboard");
    EXPECT_EQ(j["schema"], "desktop/KeyboardEvent");
    EXPECT_TRUE(j["data"].contains("event_type"));
    EXPECT_GE(j["log_time"].get<uint64_t>(), last);
    last = j["log_time"].get<uint64_t>();
  }
  EXPECT_EQ(n, 20);
  r = owl("mcap doctor " + kReal + "0.5.1.mcap");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find(": ok"), std::string::npos);
}

TEST(OwlCli, RecoverThenDoctor) {
  mcap_test::TempDir d;
  auto bytes = mcap_test::read_bytes(kReal + "0.5.1.mcap");
  bytes.resize(bytes.size() - 200);  // lose the summary and footer
  auto cut = d.file("cut.mcap");
  mcap_test::write_bytes(cut, bytes);
  auto r = owl("mcap doctor " + cut);
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.out.find("PROBLEMS"), std::string::npos) << r.out;
  auto fixed = d.file("fixed.mcap");
  r = owl("mcap recover " + cut + " " + fixed);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("recovered 267 messages"), std::string::npos) << r.out;
  EXPECT_EQ(owl("mcap doctor " + fixed).rc, 0);
  r = owl("mcap info " + fixed);
  EXPECT_NE(r.out.find("messages:    267"), std::string::npos) << r.out;
}

}  // namespace
