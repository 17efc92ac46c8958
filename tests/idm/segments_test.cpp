// Segment-parallel labeling (label_segments, docs/idm-inference.md "Segments"): the plan, one segment
// equals the sequential run, a model whose labels depend only on the current frame gives exactly the
// sequential labels on a real video, the consistency checks see the stitched whole, and the output is a
// valid OWAMcap in time order.
#include "idm/label_batch.hpp"
#include "idm/labeler.hpp"
#include "idm/scripted_model.hpp"
#include "idm_test_util.hpp"
#include "mcap_tools/doctor.hpp"
#include "owa/reader.hpp"
#include "run_program.hpp"
#include "scripted_fixture.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

using namespace d2e;
using idm_test::BlackFrames;
using idm_test::enc;
using idm_test::ms;
using idm_test::TempDir;
using Fixture = idm_test::ScriptedFixture;
namespace fs = std::filesystem;

namespace {

std::vector<idm::ScreenInput> grid(size_t n, int64_t t0 = 0) {
  std::vector<idm::ScreenInput> s;
  for (size_t i = 0; i < n; ++i)
    s.push_back({t0 + static_cast<int64_t>(i) * 50 * ms, static_cast<int64_t>(i) * 50 * ms, 0});
  return s;
}

idm::LabelInput black_input(size_t n, int size = 32) {
  idm::LabelInput in;
  in.path = "manual";
  in.uris = {"/videos/v.mkv"};
  in.screens = grid(n);
  in.frames = std::make_unique<BlackFrames>(size);
  in.duration_s = static_cast<double>(n) * 0.05;
  return in;
}

void expect_valid_owamcap(const std::string& path, size_t screens) {
  EXPECT_TRUE(mcap_tools::doctor(path).ok());
  auto doc = d2e_test::run_owl("mcap doctor " + path);
  EXPECT_EQ(doc.rc, 0) << doc.out;
  owa::Reader r(path);
  owa::McapMessage m;
  auto cur = r.messages();
  uint64_t last = 0;
  size_t n = 0;
  while (cur.next(m)) {
    EXPECT_GE(m.log_time, last) << m.topic;
    last = m.log_time;
    n += m.topic == "screen";
  }
  EXPECT_EQ(n, screens);
}

}  // namespace

TEST(IdmSegments, PlanCoversEveryScreenOnceWithWarmUps) {
  auto s = grid(100);
  auto one = idm::plan_segments(s, 1, 5'000 * ms);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].warmup_begin, 0u);
  EXPECT_EQ(one[0].begin, 0u);
  EXPECT_EQ(one[0].end, 100u);
  auto three = idm::plan_segments(s, 3, 1'000 * ms);  // 1 s = 20 screens of warm-up
  ASSERT_EQ(three.size(), 3u);
  EXPECT_EQ(three[0].begin, 0u);
  EXPECT_EQ(three[0].warmup_begin, 0u);
  EXPECT_EQ(three[1].begin, 33u);
  EXPECT_EQ(three[1].warmup_begin, 13u);
  EXPECT_EQ(three[2].begin, 66u);
  EXPECT_EQ(three[2].warmup_begin, 46u);
  EXPECT_EQ(three[2].end, 100u);
  for (size_t k = 1; k < three.size(); ++k) EXPECT_EQ(three[k].begin, three[k - 1].end);
  // no overlap still starts one screen early (the gap before `begin` follows screen begin - 1)
  auto none = idm::plan_segments(s, 2, 0);
  EXPECT_EQ(none[1].warmup_begin, none[1].begin - 1);
  // a warm-up longer than what precedes starts at 0; tiny inputs get fewer segments
  EXPECT_EQ(idm::plan_segments(s, 2, 100'000 * ms)[1].warmup_begin, 0u);
  EXPECT_EQ(idm::plan_segments(grid(3), 4, 0).size(), 1u);
  EXPECT_EQ(idm::plan_segments(grid(8), 8, 0).size(), 4u);
  // auto overlap: the frames a window of screens only holds
  Fixture f;
  idm::ScriptedModel model(f.cfg(true));
  idm::Labeler lab(model, {});
  const size_t per_screen = lab.ids().token_count(data::Event::screen(0, 0, 0));
  idm::LabelConfig cfg = lab.config();  // the window resolved: a model without a training length gets 2048
  EXPECT_EQ(cfg.max_context_tokens, 2048u);
  EXPECT_EQ(idm::auto_segment_overlap_ns(lab.ids(), cfg),
            static_cast<int64_t>((2048 + per_screen - 1) / per_screen) * 50 * ms);
  cfg.segment_overlap_s = 0.25;
  EXPECT_EQ(idm::segment_overlap_ns(lab.ids(), cfg), 250 * ms);
  // a model that cannot open another session is a clear error
  struct NoSessions : idm::ScriptedModel {
    using ScriptedModel::ScriptedModel;
    std::unique_ptr<InferenceModel> new_session() override { return nullptr; }
  } lone(f.cfg(true));
  idm::LabelConfig two;
  two.segments = 2;
  auto in = black_input(40);
  EXPECT_THROW(idm::label_segments(lone, two, in), std::runtime_error);
}

TEST(IdmSegments, OneSegmentIsTheSequentialRun) {
  Fixture f;
  auto c = f.cfg(true, 16);
  c.hash_policy = true;
  idm::ScriptedModel a(c), b(c);
  idm::LabelConfig cfg;
  cfg.max_context_tokens = 256;
  idm::LabelHooks hooks;
  hooks.trace_tokens = true;
  auto in1 = black_input(200), in2 = black_input(200);
  idm::Labeler lab(a, cfg);
  auto seq = lab.run(in1, nullptr, hooks);
  auto one = idm::label_segments(b, cfg, in2, nullptr, hooks);
  EXPECT_EQ(one.actions, seq.actions);
  EXPECT_EQ(one.screens, seq.screens);
  EXPECT_EQ(one.gap_tokens, seq.gap_tokens);
  EXPECT_EQ(one.stats.segments, 1u);
  EXPECT_EQ(one.stats.warmup_screens, 0u);
  // and the metadata of a one-segment run has no segment keys (the output is what it was)
  auto md = idm::label_metadata(a, cfg, 0, "m", "in", "");
  EXPECT_FALSE(md.count("segments"));
  cfg.segments = 2;
  md = idm::label_metadata(a, cfg, 0, "m", "in", "");
  EXPECT_EQ(md.at("segments"), "2");
  EXPECT_EQ(md.at("segment_overlap_s"), "auto");
}

TEST(IdmSegments, FrameOnlyModelGivesTheSequentialLabelsOnARealVideo) {
  Fixture f;
  // 8 s of 30 fps H.264 in Matroska with a keyframe every second: segments seek into the middle
  auto video = idm_test::test_video("pattern_8s_30fps_g30.mkv", 8, 30,
                                    "-c:v libx264 -preset veryfast -g 30 -pix_fmt yuv420p");
  auto c = f.cfg(true);
  c.hash_policy = true;
  c.frame_policy = true;
  idm::ScriptedModel model(c);
  idm::LabelConfig cfg;
  cfg.max_context_tokens = 512;
  idm::LabelHooks hooks;
  hooks.trace_tokens = true;
  auto in = idm::open_input(video, model.image_size(), cfg);
  ASSERT_EQ(in.screens.size(), 160u);
  idm::Labeler lab(model, cfg);
  auto seq = lab.run(in, nullptr, hooks);
  ASSERT_GT(seq.actions.size(), 100u);
  ASSERT_EQ(seq.stats.frames_failed, 0u);
  {
    // the labels do depend on the frames: black frames give other labels
    idm::ScriptedModel m2(c);
    idm::Labeler lab2(m2, cfg);
    auto blk = black_input(160);
    EXPECT_NE(lab2.run(blk).actions, seq.actions);
  }
  for (auto [segments, overlap] : {std::pair{2u, -1.0}, std::pair{3u, 0.5}, std::pair{4u, 0.0}}) {
    SCOPED_TRACE(fmt::format("segments {} overlap {}", segments, overlap));
    idm::ScriptedModel m(c);
    idm::LabelConfig sc = cfg;
    sc.segments = segments;
    sc.segment_overlap_s = overlap;
    sc.threads = 2;
    auto sin = idm::open_input(video, m.image_size(), sc);
    size_t last_progress = 0, calls = 0;
    idm::LabelHooks h = hooks;
    h.on_screen = [&](size_t i, size_t n) {
      EXPECT_LT(i, n);
      last_progress = i, ++calls;
    };
    auto seg = idm::label_segments(m, sc, sin, nullptr, h);
    EXPECT_EQ(seg.stats.segments, segments);
    EXPECT_GT(seg.stats.warmup_screens, 0u);
    EXPECT_EQ(seg.stats.frames_failed, 0u);
    EXPECT_EQ(last_progress, 159u);
    EXPECT_EQ(calls, 160u + seg.stats.warmup_screens);
    EXPECT_EQ(seg.screens, seq.screens);
    EXPECT_EQ(seg.actions, seq.actions);        // nothing lost or duplicated at the boundaries
    EXPECT_EQ(seg.gap_tokens, seq.gap_tokens);  // every kept generation step, once, in order
    EXPECT_EQ(seg.stats.actions, seq.stats.actions);
    EXPECT_EQ(seg.checks.total(), seq.checks.total());
    if (overlap != 0) {
      EXPECT_GT(seg.stats.warmup_actions, 0u);  // generated in the warm-ups and discarded
    }
  }
  // through label_batch: one stitched file, valid, in time order, with the segment settings recorded
  fs::copy_file(video, f.dir.file("v.mkv"));
  idm::ScriptedModel m(c);
  idm::BatchOptions o;
  o.inputs = {f.dir.file("v.mkv")};
  o.output = f.dir.file("out/v.mcap");
  o.progress = false;
  o.config = cfg;
  o.config.segments = 2;
  auto r = idm::label_batch(m, o);
  ASSERT_EQ(r.labeled, 1u);
  expect_valid_owamcap(o.output, 160);
  owa::Reader rd(o.output);
  auto md = rd.metadata();
  ASSERT_EQ(md.size(), 1u);
  EXPECT_EQ(md[0].metadata.at("segments"), "2");
  EXPECT_EQ(md[0].metadata.at("segments_used"), "2");
  size_t actions = 0;
  owa::McapMessage msg;
  auto cur = rd.messages(owa::ReadFilter::only({"keyboard", "mouse/raw"}));
  while (cur.next(msg)) ++actions;
  EXPECT_EQ(actions, seq.actions.size());
}

TEST(IdmSegments, ConsistencyChecksSeeTheStitchedWhole) {
  Fixture f;
  using data::Event;
  using data::KeyAction;
  // 40 screens, 2 segments: segment 1 keeps screens 20.. (t >= 1.000 s), warm-up from screen 14 (0.700 s)
  auto script = [](idm::ScriptedModel& m) {
    m.script_gap(950 * ms, {enc(m, Event::keyboard(960 * ms, 65, KeyAction::Press))});        // last gap of segment 0
    m.script_gap(1'000 * ms, {enc(m, Event::keyboard(1'010 * ms, 65, KeyAction::Release))});  // first of 1
    m.script_gap(800 * ms, {enc(m, Event::keyboard(810 * ms, 66, KeyAction::Press))});        // in 1's warm-up
    m.script_gap(1'250 * ms, {enc(m, Event::keyboard(1'260 * ms, 66, KeyAction::Release))});
    m.script_gap(500 * ms, {enc(m, Event::keyboard(510 * ms, 67, KeyAction::Press))});        // never released
    m.script_gap(1'500 * ms, {enc(m, Event::keyboard(1'510 * ms, 68, KeyAction::Release))});  // no press
  };
  idm::ScriptedModel model(f.cfg(false));  // format 2: the tokens carry the screen-axis time
  script(model);
  idm::LabelConfig cfg;
  auto in = black_input(40);
  idm::Labeler lab(model, cfg);
  auto seq = lab.run(in);
  idm::ScriptedModel m2(f.cfg(false));
  script(m2);  // new_session() copies the script to segment 1's session
  idm::LabelConfig sc = cfg;
  sc.segments = 2;
  sc.segment_overlap_s = 0.3;
  auto sin = black_input(40);
  auto seg = idm::label_segments(m2, sc, sin);
  EXPECT_EQ(seg.stats.segments, 2u);
  EXPECT_EQ(seg.stats.warmup_screens, 6u);
  EXPECT_EQ(seg.stats.warmup_actions, 1u);  // the press of 66, generated again in segment 1's warm-up
  EXPECT_EQ(seg.actions, seq.actions);
  EXPECT_EQ(seg.checks.release_without_press, 1u);  // only the 68 without a press
  EXPECT_EQ(seg.checks.keys_never_released, 1u);    // only 67, released at the last screen
  ASSERT_EQ(seg.actions.size(), 6u);
  auto count = [&](uint32_t vk, KeyAction a) {
    return std::count_if(seg.actions.begin(), seg.actions.end(), [&](const Event& e) {
      return e.kind == data::EventKind::Keyboard && e.vk == vk && e.action == a;
    });
  };
  EXPECT_EQ(count(65, KeyAction::Press), 1);
  EXPECT_EQ(count(65, KeyAction::Release), 1);  // the press came from segment 0, the release from 1
  EXPECT_EQ(count(66, KeyAction::Press), 1);    // once, although two segments generated it
  EXPECT_EQ(count(66, KeyAction::Release), 1);
  EXPECT_EQ(seg.actions.back(), Event::keyboard(1'950 * ms, 67, KeyAction::Release));
  for (size_t i = 1; i < seg.actions.size(); ++i)
    EXPECT_LE(seg.actions[i - 1].timestamp_ns, seg.actions[i].timestamp_ns);
}

TEST(IdmSegments, ContextModelAgreesUpToTheFirstBoundary) {
  // A model that reads its whole window (the hash policy): segment starts do not see the true earlier
  // context, so labels after a boundary may differ; before the first boundary they are the sequential ones.
  Fixture f;
  auto c = f.cfg(true, 16);
  c.hash_policy = true;
  idm::ScriptedModel a(c), b(c);
  idm::LabelConfig cfg;
  cfg.max_context_tokens = 256;
  auto in1 = black_input(200), in2 = black_input(200);
  idm::Labeler lab(a, cfg);
  auto seq = lab.run(in1);
  idm::LabelConfig sc = cfg;
  sc.segments = 2;
  sc.segment_overlap_s = 2.0;
  auto seg = idm::label_segments(b, sc, in2);
  EXPECT_EQ(seg.screens, seq.screens);
  const int64_t boundary = 99 * 50 * ms - a.tau_ns();  // output time of the last gap before screen 100
  auto before = [&](const std::vector<data::Event>& v) {
    std::vector<data::Event> r;
    for (auto& e : v)
      if (e.timestamp_ns < boundary) r.push_back(e);
    return r;
  };
  ASSERT_GT(before(seq.actions).size(), 50u);
  EXPECT_EQ(before(seg.actions), before(seq.actions));
  for (size_t i = 1; i < seg.actions.size(); ++i)
    EXPECT_LE(seg.actions[i - 1].timestamp_ns, seg.actions[i].timestamp_ns);
  // similar amounts after it
  const double n_seq = static_cast<double>(seq.actions.size()), n_seg = static_cast<double>(seg.actions.size());
  EXPECT_NEAR(n_seg / n_seq, 1.0, 0.25);
}
