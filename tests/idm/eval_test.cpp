// owl idm eval's metrics: idm.md §4.6's worked example, self-comparison, shifted copies, null and
// infinite cases, bad inputs, batches, plots.
#include "idm/eval.hpp"

#include "idm/plot.hpp"
#include "idm_test_util.hpp"
#include "owa/media_ref.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>

using namespace d2e;
using idm_test::McapBuilder;
using idm_test::ms;
using idm_test::TempDir;
namespace fs = std::filesystem;

namespace {

constexpr int64_t kEpoch = 1'750'000'000'000'000'000;  // a GT recording with wall-clock log times

// §4.6: 4 bins of 50 ms. GT has epoch log times (pts from 0), the prediction starts at 0.
void worked_example(const std::string& gt, const std::string& pred) {
  {
    McapBuilder g(gt);
    g.screen(kEpoch, 0);
    g.mouse(kEpoch + 10 * ms, 3, 0);
    g.key(kEpoch + 30 * ms, true, 87);
    g.key(kEpoch + 70 * ms, false, 87);
    g.mouse(kEpoch + 105 * ms, -1, 2);
    g.mouse(kEpoch + 110 * ms, -1, 3);      // bin 2 sums to (-2, 5)
    g.mouse(kEpoch + 120 * ms, 9, 9, 0x1);  // a click with movement: movement ignored, LEFT_DOWN counted
    g.key(kEpoch + 160 * ms, true, 87);
    g.key(kEpoch + 170 * ms, true, 87);
    g.screen(kEpoch + 200 * ms, 200 * ms);
  }
  {
    McapBuilder p(pred);
    p.screen(0, 0);
    p.mouse(20 * ms, 2, 1);
    p.key(30 * ms, true, 87);
    p.mouse(60 * ms, 1, -1);
    p.mouse(115 * ms, -4, 4);
    p.mouse(121 * ms, 0, 0, 0x1);
    p.key(120 * ms, true, 65);
    p.key(130 * ms, true, 65);
    p.key(160 * ms, true, 87);
    p.key(170 * ms, true, 68);
    p.screen(200 * ms, 200 * ms);
  }
}

}  // namespace

TEST(IdmEval, WorkedExampleGivesExactlyItsNumbers) {
  TempDir d;
  worked_example(d.file("gt.mcap"), d.file("pred.mcap"));
  auto r = idm::evaluate_files(d.file("gt.mcap"), d.file("pred.mcap"), {});
  const auto& m = r.metrics;
  EXPECT_EQ(m.num_bins, 4u);
  EXPECT_DOUBLE_EQ(m.duration_sec, 0.2);
  ASSERT_TRUE(m.pearson_x && m.pearson_y);
  EXPECT_NEAR(*m.pearson_x, 0.8859, 5e-5);
  EXPECT_NEAR(*m.pearson_y, 0.9177, 5e-5);
  EXPECT_EQ(m.move_samples, 3u);
  ASSERT_TRUE(m.scale_ratio_x && m.scale_ratio_y);
  EXPECT_NEAR(*m.scale_ratio_x, 1.40, 1e-12);
  EXPECT_NEAR(*m.scale_ratio_y, 1.20, 1e-12);
  ASSERT_TRUE(m.key_accuracy);
  EXPECT_DOUBLE_EQ(*m.key_accuracy, 0.2);
  EXPECT_EQ(m.key_samples, 5u);
  ASSERT_TRUE(m.button_accuracy);  // (b2, LEFT_DOWN) matches
  EXPECT_DOUBLE_EQ(*m.button_accuracy, 1.0);
  EXPECT_EQ(m.button_samples, 1u);

  // The JSON has evaluate.py's keys in its order, Python float forms, then the extra object.
  auto text = idm::metrics_json(m, true);
  const char* order[] = {"\"config\"",
                         "\"bin_size_ms\": 50.0",
                         "\"empty_bins_as_correct\": false",
                         "\"summary\"",
                         "\"duration_sec\": 0.2",
                         "\"num_bins\": 4",
                         "\"mouse_move\"",
                         "\"pearson_x\": 0.88",
                         "\"pearson_y\": 0.91",
                         "\"scale_ratio_x\": 1.4",
                         "\"scale_ratio_y\": 1.2",
                         "\"sample_count\": 3",
                         "\"mouse_button\"",
                         "\"button_accuracy\": 1.0",
                         "\"sample_count\": 1",
                         "\"keyboard\"",
                         "\"key_accuracy\": 0.2",
                         "\"sample_count\": 5"};
  size_t pos = 0;
  for (auto* k : order) {
    auto p = text.find(k, pos);
    ASSERT_NE(p, std::string::npos) << k << " in\n" << text;
    pos = p;
  }
  EXPECT_EQ(text.find("extra"), std::string::npos);
  auto j = nlohmann::json::parse(idm::metrics_json(m));
  EXPECT_TRUE(j["extra"].contains("pearson_all_bins_x"));
  EXPECT_EQ(text.rfind("{\n  \"config\": {\n    \"bin_size_ms\": 50.0,\n", 0), 0u) << text;
}

TEST(IdmEval, EmptyBinsAsCorrect) {
  TempDir d;
  worked_example(d.file("gt.mcap"), d.file("pred.mcap"));
  idm::EvalOptions o;
  o.empty_bins_as_correct = true;
  auto m = idm::evaluate_files(d.file("gt.mcap"), d.file("pred.mcap"), o).metrics;
  // keyboard: no bin is empty; buttons: bins 0, 1, 3 are empty on both sides -> 3 more correct samples
  EXPECT_EQ(m.key_samples, 5u);
  EXPECT_EQ(m.button_samples, 4u);
  EXPECT_DOUBLE_EQ(*m.button_accuracy, 1.0);
}

TEST(IdmEval, PythonFloatRepr) {
  EXPECT_EQ(idm::py_float(50), "50.0");
  EXPECT_EQ(idm::py_float(0.2), "0.2");
  EXPECT_EQ(idm::py_float(1.0 / 3), "0.3333333333333333");
  EXPECT_EQ(idm::py_float(1e-5), "1e-05");
  EXPECT_EQ(idm::py_float(0.0001), "0.0001");
  EXPECT_EQ(idm::py_float(1e16), "1e+16");
  EXPECT_EQ(idm::py_float(123456789012345.0), "123456789012345.0");
  EXPECT_EQ(idm::py_float(-2.5), "-2.5");
  EXPECT_EQ(idm::py_float(std::numeric_limits<double>::infinity()), "Infinity");
}

namespace {

// A recording with varied movement, keys and clicks over `seconds`; `shift` moves every action later.
void synthetic(const std::string& path, int64_t base, int64_t shift, int seconds = 4) {
  McapBuilder b(path);
  uint64_t h = 12345;
  auto rnd = [&] {
    h = h * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<int64_t>((h >> 33) % 1000);
  };
  for (int64_t t = 0; t <= seconds * 1000; t += 50) b.screen(base + t * ms, t * ms);
  for (int64_t t = 5; t < seconds * 1000 - 300; t += 7) {
    const int64_t at = base + (t + shift) * ms;
    const int64_t r = rnd();
    b.mouse(at, (r % 21) - 10 + ((t / 500) % 2 ? 8 : -8), (r / 21 % 15) - 7);
    if (r < 40) b.key(at + 1, true, 65 + static_cast<int>(r % 4));
    if (r > 960) b.key(at + 1, false, 65 + static_cast<int>(r % 4));
    if (r > 500 && r < 510) b.mouse(at + 2, 0, 0, 0x1);
    if (r > 600 && r < 610) b.mouse(at + 2, 0, 0, 0x2);
  }
}

}  // namespace

TEST(IdmEval, GroundTruthAgainstItselfScoresPerfectly) {
  TempDir d;
  synthetic(d.file("gt.mcap"), kEpoch, 0);
  synthetic(d.file("pred.mcap"), 0, 0);  // same events, times from 0: alignment by the first screen's pts
  auto m = idm::evaluate_files(d.file("gt.mcap"), d.file("pred.mcap"), {}).metrics;
  EXPECT_DOUBLE_EQ(*m.pearson_x, 1.0);
  EXPECT_DOUBLE_EQ(*m.pearson_y, 1.0);
  EXPECT_DOUBLE_EQ(*m.scale_ratio_x, 1.0);
  EXPECT_DOUBLE_EQ(*m.scale_ratio_y, 1.0);
  EXPECT_DOUBLE_EQ(*m.key_accuracy, 1.0);
  EXPECT_DOUBLE_EQ(*m.button_accuracy, 1.0);
  EXPECT_DOUBLE_EQ(*m.pearson_all_x, 1.0);
  EXPECT_GT(m.key_samples, 10u);
  EXPECT_GT(m.button_samples, 3u);
}

TEST(IdmEval, TimeShiftedCopyScoresWorse) {
  TempDir d;
  synthetic(d.file("gt.mcap"), kEpoch, 0);
  synthetic(d.file("pred.mcap"), 0, 120);  // every action 120 ms late
  auto m = idm::evaluate_files(d.file("gt.mcap"), d.file("pred.mcap"), {}).metrics;
  EXPECT_LT(*m.pearson_x, 0.9);
  EXPECT_LT(*m.pearson_y, 0.5);
  EXPECT_LT(*m.key_accuracy, 0.5);
  EXPECT_LT(*m.button_accuracy, 0.5);
}

TEST(IdmEval, NullAndInfiniteCases) {
  TempDir d;
  {
    McapBuilder g(d.file("gt.mcap"));
    g.screen(0, 0);
    g.mouse(10 * ms, 5, 5);
    g.mouse(60 * ms, 3, 1);
    g.screen(200 * ms, 200 * ms);
    McapBuilder still(d.file("still.mcap"));
    still.screen(0, 0);
    still.key(10 * ms, true, 65);
    still.screen(200 * ms, 200 * ms);
  }
  // prediction without movement: scale null; Pearson over GT-only bins has zero variance on P: null
  auto a = idm::evaluate_files(d.file("gt.mcap"), d.file("still.mcap"), {}).metrics;
  EXPECT_FALSE(a.scale_ratio_x);
  EXPECT_FALSE(a.pearson_x);
  EXPECT_EQ(a.move_samples, 2u);
  // GT without movement while the prediction moved: q = 0 -> Infinity
  auto b = idm::evaluate_files(d.file("still.mcap"), d.file("gt.mcap"), {}).metrics;
  ASSERT_TRUE(b.scale_ratio_x);
  EXPECT_TRUE(std::isinf(*b.scale_ratio_x));
  auto text = idm::metrics_json(b);
  EXPECT_NE(text.find("\"scale_ratio_x\": Infinity"), std::string::npos) << text;
  EXPECT_NE(text.find("\"pearson_x\": null"), std::string::npos);
  // no keyboard events anywhere: accuracy null, sample_count 0
  auto c = idm::evaluate_files(d.file("gt.mcap"), d.file("gt.mcap"), {}).metrics;
  EXPECT_FALSE(c.key_accuracy);
  EXPECT_EQ(c.key_samples, 0u);
  EXPECT_FALSE(c.button_accuracy);
  // one moved bin only: < 2 Pearson entries -> null
  EXPECT_FALSE(idm::pearson({1.0}, {2.0}));
  EXPECT_FALSE(idm::scale_ratio(0, 0));
}

TEST(IdmEval, EventAtTheEndStopsBinning) {
  TempDir d;
  {
    McapBuilder g(d.file("gt.mcap"));
    g.screen(0, 0);
    g.key(100 * ms, true, 65);  // exactly at end: not counted
    g.screen(100 * ms, 100 * ms);
    McapBuilder p(d.file("p.mcap"));
    p.screen(0, 0);
    p.screen(100 * ms, 100 * ms);
  }
  auto m = idm::evaluate_files(d.file("gt.mcap"), d.file("p.mcap"), {}).metrics;
  EXPECT_EQ(m.num_bins, 2u);
  EXPECT_EQ(m.key_samples, 0u);
}

TEST(IdmEval, BadInputsNameTheFile) {
  TempDir d;
  {
    McapBuilder g(d.file("gt.mcap"));
    g.screen(0, 0);
    g.screen(100 * ms, 100 * ms);
    McapBuilder late(d.file("late.mcap"));
    late.screen(0, 500 * ms);
    late.screen(100 * ms, 600 * ms);
    McapBuilder noscreen(d.file("noscreen.mcap"));
    noscreen.key(0, true, 65);
  }
  std::ofstream(d.file("garbage.mcap")) << "this is not an mcap file at all, just text";
  auto expect_error = [&](const std::string& a, const std::string& b, const std::string& names,
                          const std::string& says) {
    try {
      idm::evaluate_files(a, b, {});
      ADD_FAILURE() << "no error for " << a << " vs " << b;
    } catch (const idm::EvalError& e) {
      EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  expect_error(d.file("gt.mcap"), d.file("late.mcap"), "late.mcap", "no temporal overlap");
  expect_error(d.file("gt.mcap"), d.file("noscreen.mcap"), "noscreen.mcap", "screen");
  expect_error(d.file("garbage.mcap"), d.file("gt.mcap"), "garbage.mcap", "garbage.mcap");
  expect_error(d.file("gt.mcap"), d.file("missing.mcap"), "missing.mcap", "no such file");
}

TEST(IdmEval, PooledAndMeanOfEpisodes) {
  TempDir d;
  synthetic(d.file("a.mcap"), kEpoch, 0);
  synthetic(d.file("b.mcap"), 0, 0);
  synthetic(d.file("c.mcap"), 0, 120);
  std::vector<idm::EpisodeResult> eps(2);
  eps[0].name = "one", eps[0].game = "g", eps[0].result = idm::evaluate_files(d.file("a.mcap"), d.file("b.mcap"), {});
  eps[1].name = "two", eps[1].game = "g", eps[1].result = idm::evaluate_files(d.file("a.mcap"), d.file("c.mcap"), {});
  auto s = idm::summarize({&eps[0], &eps[1]}, {});
  EXPECT_EQ(s.episodes, 2u);
  EXPECT_NEAR(*s.mean.key_accuracy, (*eps[0].result->metrics.key_accuracy + *eps[1].result->metrics.key_accuracy) / 2,
              1e-12);
  const double pooled = static_cast<double>(eps[0].result->samples.key_hits + eps[1].result->samples.key_hits) /
                        static_cast<double>(eps[0].result->samples.key_count + eps[1].result->samples.key_count);
  EXPECT_NEAR(*s.pooled.key_accuracy, pooled, 1e-12);
  EXPECT_EQ(s.pooled.num_bins, eps[0].result->metrics.num_bins * 2);
}

TEST(IdmEvalCli, BatchOfDirectoriesWithABadPair) {
  TempDir d;
  for (auto* sub : {"gt/gameA", "gt/gameB", "pred/gameA", "pred/gameB"}) fs::create_directories(d.path / sub);
  synthetic(d.file("gt/gameA/ep1.mcap"), kEpoch, 0);
  synthetic(d.file("pred/gameA/ep1.mcap"), 0, 0);
  synthetic(d.file("gt/gameA/ep2.mcap"), kEpoch, 0);
  synthetic(d.file("pred/gameA/ep2.mcap"), 0, 100);
  synthetic(d.file("gt/gameB/ep3.mcap"), kEpoch, 0);
  std::ofstream(d.file("pred/gameB/ep3.mcap")) << "broken";
  auto r = d2e_test::run_owl("idm eval " + d.file("gt") + " " + d.file("pred") + " --json " + d.file("out.json") +
                             " --csv " + d.file("t.csv") + " --markdown " + d.file("t.md") + " --plot " +
                             d.file("plots"));
  EXPECT_EQ(r.rc, 1) << r.out;  // one pair failed
  EXPECT_NE(r.out.find("ep3.mcap"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| gameA | mean_of_episodes | 2 | 0 |"), std::string::npos) << r.out;
  auto j = nlohmann::json::parse(std::ifstream(d.file("out.json")));
  ASSERT_EQ(j["episodes"].size(), 3u);
  EXPECT_DOUBLE_EQ(j["episodes"][0]["metrics"]["keyboard"]["key_accuracy"].get<double>(), 1.0);
  EXPECT_TRUE(j["episodes"][2].contains("error"));
  EXPECT_EQ(j["games"]["gameA"]["episodes"].get<int>(), 2);
  EXPECT_EQ(j["games"]["gameB"]["failed"].get<int>(), 1);
  EXPECT_TRUE(j["all"]["pooled"].contains("mouse_move"));
  std::ifstream csv(d.file("t.csv"));
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("game,aggregate,episodes", 0), 0u);
  EXPECT_TRUE(fs::exists(d.file("plots/gameA_ep1.png")));
}

TEST(IdmEvalCli, SinglePairPrintsReferenceJsonAndPlots) {
  TempDir d;
  synthetic(d.file("gt.mcap"), kEpoch, 0, 6);
  synthetic(d.file("pred.mcap"), 0, 60, 6);
  auto r = d2e_test::run_program(d2e_test::owl_program() + " idm eval " + d.file("gt.mcap") + " " +
                                 d.file("pred.mcap") + " --bin-ms 100 --plot " + d.file("p") + " --json 2>/dev/null");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_DOUBLE_EQ(j["config"]["bin_size_ms"].get<double>(), 100.0);
  EXPECT_EQ(j["summary"]["num_bins"].get<int>(), 60);
  auto png = d.file("p/pred.png");
  ASSERT_TRUE(fs::exists(png));
  std::ifstream f(png, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), {});
  auto img = owa::decode_image(bytes.data(), bytes.size());
  EXPECT_EQ(img.width, 1400);
  if (const char* keep = std::getenv("D2E_IDM_KEEP_PLOT"))
    fs::copy_file(png, keep, fs::copy_options::overwrite_existing);
  auto bad = d2e_test::run_owl("idm eval " + d.file("gt.mcap") + " " + d.file("nothing.mcap"));
  EXPECT_EQ(bad.rc, 1);
  EXPECT_NE(bad.out.find("nothing.mcap"), std::string::npos) << bad.out;
}

// Issue 28 item 1: a report (--json, --markdown, --csv) that names an input is refused before any work.
TEST(IdmEvalCli, ReportsNeverOverwriteWhatIsScored) {
  TempDir d;
  synthetic(d.file("gt.mcap"), kEpoch, 0, 6);
  synthetic(d.file("pred.mcap"), 0, 60, 6);
  auto bytes = [](const std::string& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(f)), {});
  };
  const std::string gt = bytes(d.file("gt.mcap")), pred = bytes(d.file("pred.mcap"));
  for (const char* flag : {"--json", "--markdown", "--csv"}) {
    // another name of the ground truth, and the prediction itself
    for (const std::string& target : {d.path.string() + "/./gt.mcap", d.file("pred.mcap")}) {
      auto r = d2e_test::run_owl("idm eval " + d.file("gt.mcap") + " " + d.file("pred.mcap") + " " + flag + " " +
                                 target);
      EXPECT_EQ(r.rc, 1) << flag << " " << target << ": " << r.out;
      EXPECT_NE(r.out.find("is the same file as the input"), std::string::npos) << r.out;
    }
  }
  EXPECT_TRUE(bytes(d.file("gt.mcap")) == gt);
  EXPECT_TRUE(bytes(d.file("pred.mcap")) == pred);
  // a batch of directories: a report over one of the scored files
  for (auto* sub : {"g", "p"}) fs::create_directories(d.path / sub);
  synthetic(d.file("g/ep.mcap"), kEpoch, 0);
  synthetic(d.file("p/ep.mcap"), 0, 0);
  const std::string ep = bytes(d.file("p/ep.mcap"));
  auto r = d2e_test::run_owl("idm eval " + d.file("g") + " " + d.file("p") + " --csv " + d.file("p/ep.mcap"));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_TRUE(bytes(d.file("p/ep.mcap")) == ep);
  // distinct reports still work
  r = d2e_test::run_owl("idm eval " + d.file("gt.mcap") + " " + d.file("pred.mcap") + " --json " + d.file("r.json"));
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(fs::exists(d.file("r.json")));
}

// Issue 27 item 3: one pair prints a summary for people, with a reason wherever a metric is undefined;
// --json prints evaluate.py's JSON instead.
TEST(IdmEvalCli, SinglePairPrintsASummaryForPeople) {
  TempDir d;
  synthetic(d.file("gt.mcap"), kEpoch, 0, 6);
  synthetic(d.file("pred.mcap"), 0, 60, 6);
  auto r = d2e_test::run_program(d2e_test::owl_program() + " idm eval " + d.file("gt.mcap") + " " +
                                 d.file("pred.mcap") + " --json " + d.file("r.json") + " 2>/dev/null");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("the player:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the prediction:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Pearson X"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("acting:"), std::string::npos) << r.out;
  auto j = nlohmann::json::parse(std::ifstream(d.file("r.json")));  // --json FILE: the JSON beside it
  EXPECT_TRUE(j["extra"].contains("acts_when_player_acted"));
  // a prediction without any action: every undefined metric says why
  {
    McapBuilder b(d.file("empty.mcap"));  // screens only
    for (int64_t t = 0; t <= 6000; t += 50) b.screen(t * ms, t * ms);
  }
  r = d2e_test::run_program(d2e_test::owl_program() + " idm eval " + d.file("gt.mcap") + " " + d.file("empty.mcap") +
                            " 2>/dev/null");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("no predicted mouse movement: Pearson undefined"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the prediction: 0 mouse moves, 0 key presses"), std::string::npos) << r.out;
  r = d2e_test::run_program(d2e_test::owl_program() + " idm eval " + d.file("gt.mcap") + " " + d.file("empty.mcap") +
                            " --json 2>/dev/null");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto k = nlohmann::json::parse(r.out);
  EXPECT_TRUE(k["mouse_move"]["pearson_x"].is_null());
  EXPECT_DOUBLE_EQ(k["extra"]["acts_when_player_acted"].get<double>(), 0.0);
}
