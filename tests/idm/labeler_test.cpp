// The Algorithm 1 loop over a scripted token source: stopping and unwrapping (idm.md §3.6, §3.8),
// tau handling, token limits, decode failures, cache modes (exact == recompute token for token),
// consistency checks, few-shot prefix, real video input, and the OWAMcap output (owl mcap doctor,
// @mcap/core).
#include "idm/labeler.hpp"

#include "idm/scripted_model.hpp"
#include "idm_test_util.hpp"
#include "mcap_tools/doctor.hpp"
#include "owa/reader.hpp"
#include "run_program.hpp"
#include "scripted_fixture.hpp"
#include "util/error.hpp"

#include <gtest/gtest.h>

#include <sstream>

using namespace d2e;
using idm::CacheMode;
using idm_test::BlackFrames;
using idm_test::enc;
using idm_test::McapBuilder;
using idm_test::ms;
using idm_test::TempDir;
using Fixture = idm_test::ScriptedFixture;
namespace fs = std::filesystem;

namespace {

// The reference's loop (plain argmax, the time stop ends a gap): the configuration of the tests of
// Algorithm 1's stop rules (idm.md §3.6, §3.8). The default (constrained decoding) is tested below.
idm::LabelConfig reference_loop() {
  idm::LabelConfig c;
  c.constrained = false;
  return c;
}

// Black frames for inputs built by hand.
idm::LabelInput screens_at(std::vector<int64_t> ts, int size = 32) {
  idm::LabelInput in;
  in.path = "manual";
  in.uris = {"/videos/v.mkv"};
  for (auto t : ts) in.screens.push_back({t, t, 0});
  in.frames = std::make_unique<BlackFrames>(size);
  in.duration_s = static_cast<double>(ts.back() - ts.front()) / 1e9 + 0.05;
  return in;
}

}  // namespace

TEST(IdmLoop, WorkedTimelineOfSection3_8) {
  Fixture f;
  idm::ScriptedModel model(f.cfg(false));  // format 2: tokens carry a + tau
  model.script_gap(50 * ms, {enc(model, data::Event::mouse(90 * ms, 4, -2)),
                             enc(model, data::Event::keyboard(100 * ms, 65, data::KeyAction::Press))});
  model.script_gap(100 * ms, {enc(model, data::Event::mouse(160 * ms, 1, 1))});
  auto in = screens_at({50 * ms, 100 * ms, 150 * ms});
  idm::Labeler lab(model, reference_loop());
  auto out = lab.run(in);
  ASSERT_EQ(out.actions.size(), 3u);  // mouse, press, and the release the checks add at the end
  EXPECT_EQ(out.actions[0].kind, data::EventKind::MouseRaw);
  EXPECT_EQ(out.actions[0].timestamp_ns, 0);  // max(0, 0.090 - 0.100)
  EXPECT_EQ(out.actions[0].dx, 4);
  EXPECT_EQ(out.actions[1].kind, data::EventKind::Keyboard);
  EXPECT_EQ(out.actions[1].timestamp_ns, 0);  // the tie 0.100 was accepted, written at 0.000
  EXPECT_EQ(out.actions[2].action, data::KeyAction::Release);
  EXPECT_EQ(out.actions[2].timestamp_ns, 150 * ms);
  EXPECT_EQ(out.checks.keys_never_released, 1u);
  EXPECT_EQ(out.stats.stop_decode, 1u);  // gap 1 ended by <SCREEN>
  EXPECT_EQ(out.stats.stop_time, 1u);    // gap 2: 0.150 < 0.160
  EXPECT_EQ(out.stats.gaps, 2u);
  EXPECT_EQ(out.screens.size(), 3u);
}

TEST(IdmLoop, UnwrapRules) {
  idm::Unwrapper u;
  u.input(9'990 * ms);
  EXPECT_EQ(u.peek(0), 10'000 * ms);  // 9.990 > 0.000: a wrap
  u.input(1'100 * ms);
  EXPECT_EQ(u.peek(1'095 * ms), 11'095 * ms);  // backwards: read as +10 s
  EXPECT_EQ(u.peek(1'100 * ms), 1'100 * ms);   // equal is not backwards
  u.input(21'100 * ms);
  EXPECT_EQ(u.peek(1'200 * ms), 21'200 * ms);
  u.accept(1'200 * ms);
  EXPECT_EQ(u.last, 21'200 * ms);
  EXPECT_EQ(u.peek(1'150 * ms), 31'150 * ms);
}

TEST(IdmLoop, WrapAcrossTenSecondsAndBackwardsStops) {
  Fixture f;
  idm::ScriptedModel model(f.cfg(false));
  // gap after 9.950: d = 0.000 is 10.000 (a wrap, and a tie with the next screen: accepted);
  // then d = 9.990 goes backwards -> +10 s -> stop
  model.script_gap(9'950 * ms, {enc(model, data::Event::mouse(10'000 * ms, 1, 0)),
                                enc(model, data::Event::mouse(9'990 * ms, 2, 0))});
  auto in = screens_at({9'950 * ms, 10'000 * ms});
  idm::Labeler lab(model, reference_loop());
  auto out = lab.run(in);
  ASSERT_EQ(out.actions.size(), 1u);
  EXPECT_EQ(out.actions[0].timestamp_ns, 9'900 * ms);  // 10.000 - tau
  EXPECT_EQ(out.stats.stop_time, 1u);
}

TEST(IdmLoop, TrueTimestampModelsGetTauAddedBack) {
  Fixture f;
  for (bool true_ts : {true, false}) {
    idm::ScriptedModel model(f.cfg(true_ts));
    // format 3: the action at a = 1.010 comes after the frame at 1.100 (a + tau = 1.110 <= 1.150)
    model.script_gap(1'100 * ms, {enc(model, data::Event::mouse(1'010 * ms, 7, 0))});
    auto in = screens_at({1'050 * ms, 1'100 * ms, 1'150 * ms});
    idm::Labeler lab(model, reference_loop());
    auto out = lab.run(in);
    if (true_ts) {
      ASSERT_EQ(out.actions.size(), 1u);
      EXPECT_EQ(out.actions[0].timestamp_ns, 1'010 * ms);  // tau subtracted again on output
      // the window holds the event with its true timestamp, as in training
      auto ctx = model.context();
      auto ev = enc(model, data::Event::mouse(1'010 * ms, 7, 0));
      EXPECT_NE(std::search(ctx.begin(), ctx.end(), ev.begin(), ev.end()), ctx.end());
    } else {
      EXPECT_TRUE(out.actions.empty());  // 1.010 < last 1.100: a wrap, +10 s, stop
      EXPECT_EQ(out.stats.stop_time, 1u);
    }
  }
}

// Issue 25 (round 4): a model trained with every mouse delta of its input padded (train.history_dropout 1)
// reads <pad> where the loop generated a delta, in the tokens fed back and in its window; the labels keep the
// decoded deltas, and the blinded re-encoding matches what was fed (no take-back).
TEST(IdmLoop, ABlindModelReadsPadsWhereMouseDeltasWere) {
  Fixture f;
  for (bool blind : {true, false}) {
    auto cfg = f.cfg(true);
    cfg.blind_mouse_history = blind;
    idm::ScriptedModel model(cfg);
    const auto mouse = data::Event::mouse(1'010 * ms, 7, -3);
    const auto key = data::Event::keyboard(1'020 * ms, 65, data::KeyAction::Press);
    model.script_gap(1'100 * ms, {enc(model, mouse), enc(model, key)});
    auto in = screens_at({1'050 * ms, 1'100 * ms, 1'150 * ms});
    idm::Labeler lab(model, reference_loop());
    auto out = lab.run(in);
    ASSERT_GE(out.actions.size(), 2u) << blind;
    EXPECT_EQ(out.actions[0].dx, 7) << blind;
    EXPECT_EQ(out.actions[0].dy, -3) << blind;
    EXPECT_EQ(out.stats.reencoded_differs, 0u) << blind;
    auto padded = enc(model, mouse);
    std::fill(padded.begin() + 5, padded.begin() + 15, model.ids().vocabulary().pad_id());
    const auto plain = enc(model, mouse), k = enc(model, key);
    const auto& ctx = model.context();
    auto found = [&](const std::vector<int32_t>& t) {
      return std::search(ctx.begin(), ctx.end(), t.begin(), t.end()) != ctx.end();
    };
    EXPECT_EQ(found(padded), blind);
    EXPECT_EQ(found(plain), !blind);
    EXPECT_TRUE(found(k)) << blind;  // keys are read as they are
  }
}

// A scripted model whose logits pass through shape() (the scripted ones are one-hot 1.0 at the script's token).
class ShapedModel : public idm::ScriptedModel {
 public:
  using ScriptedModel::ScriptedModel;
  std::vector<float> prefill(std::span<const int32_t> t,
                             std::span<const std::shared_ptr<const idm::FrameFeatures>> f) override {
    return shape(ScriptedModel::prefill(t, f));
  }
  std::vector<float> append(std::span<const int32_t> t,
                            std::span<const std::shared_ptr<const idm::FrameFeatures>> f) override {
    return shape(ScriptedModel::append(t, f));
  }

 protected:
  virtual std::vector<float> shape(std::vector<float> l) = 0;
};

// A scripted model made sure of every token (its one-hot logits times 100) but two: a mouse event's x sign, where
// p(+) is 0.6 (the script's sign is +, whatever is fed), and y's units digit, where 5 and 9 are equally likely.
class UnsureDeltaModel : public ShapedModel {
 public:
  using ShapedModel::ShapedModel;

 private:
  std::vector<float> shape(std::vector<float> l) override {
    for (auto& x : l) x *= 100;
    const auto& v = ids().vocabulary();
    const auto& ctx = context();
    size_t s = ctx.size();
    while (s-- > 0 && ctx[s] != v.id("<EVENT_START>")) {
    }
    if (s >= ctx.size() || s + 1 >= ctx.size() || ctx[s + 1] != v.id("<MOUSE>")) return l;
    const size_t pos = ctx.size() - s;  // the next token's position in the event
    if (pos == data::kMouseDeltaBegin) {
      l[static_cast<size_t>(v.id("<SIGN_PLUS>"))] = static_cast<float>(std::log(0.6));
      l[static_cast<size_t>(v.id("<SIGN_MINUS>"))] = static_cast<float>(std::log(0.4));
    } else if (pos == data::kMouseDeltaEnd - 1) {
      for (int d = 0; d < 10; ++d) l[static_cast<size_t>(v.id("<" + std::to_string(d) + ">"))] = -100;
      l[static_cast<size_t>(v.id("<5>"))] = l[static_cast<size_t>(v.id("<9>"))] = 0;
    }
    return l;
  }
};

// --mouse-deltas mean: each axis is its expected value, rounded, and the model is fed those tokens (<pad> for a blind
// model); greedy takes the likelier sign and the first of two equally likely digits.
TEST(IdmLoop, MeanMouseDeltasAreTheModelsExpectedValue) {
  Fixture f;
  for (bool blind : {false, true}) {
    for (bool mean : {false, true}) {
      auto cfg = f.cfg(true);
      cfg.blind_mouse_history = blind;
      UnsureDeltaModel model(cfg);
      model.script_gap(1'100 * ms, {enc(model, data::Event::mouse(1'010 * ms, 8, 5))});
      auto in = screens_at({1'050 * ms, 1'100 * ms, 1'150 * ms});
      idm::LabelConfig lc;
      lc.mean_mouse_deltas = mean;
      idm::Labeler lab(model, lc);
      auto out = lab.run(in);
      const std::string what = std::string(blind ? "blind" : "sighted") + (mean ? " mean" : " greedy");
      ASSERT_EQ(out.actions.size(), 1u) << what;
      // x: p(+) 0.6 of |x| 8 (the script's digits after either sign), y: + then 0, 0, 0 and 5 or 9
      EXPECT_EQ(out.actions[0].dx, mean ? 2 : 8) << what;  // 0.6 * 8 - 0.4 * 8 = 1.6
      EXPECT_EQ(out.actions[0].dy, mean ? 7 : 5) << what;
      EXPECT_EQ(out.stats.mean_deltas, mean ? 2u : 0u) << what;
      EXPECT_EQ(out.stats.reencoded_differs, 0u) << what;
      // what the model holds is the event as labeled (its deltas padded for a blind model), nothing of the branches
      auto ev = enc(model, data::Event::mouse(1'010 * ms, out.actions[0].dx, out.actions[0].dy));
      if (blind) std::fill(ev.begin() + 5, ev.begin() + 15, model.ids().vocabulary().pad_id());
      const auto& ctx = model.context();
      EXPECT_NE(std::search(ctx.begin(), ctx.end(), ev.begin(), ev.end()), ctx.end()) << what;
      EXPECT_EQ(std::count(ctx.begin(), ctx.end(), model.ids().vocabulary().id("<SIGN_MINUS>")), 0) << what;
    }
  }
  // the loops it cannot run in: sampling, unconstrained, recompute
  Fixture g;
  UnsureDeltaModel model(g.cfg(true));
  for (int k = 0; k < 3; ++k) {
    idm::LabelConfig lc;
    lc.mean_mouse_deltas = true;
    if (k == 0) lc.decoding.temperature = 1;
    if (k == 1) lc.constrained = false;
    if (k == 2) lc.mode = CacheMode::Recompute;
    EXPECT_THROW(idm::Labeler(model, lc), std::invalid_argument) << k;
  }
}

// A scripted model that doubts its key events: where an action's type is chosen, until it has emitted a key, it gives
// p(<KEYBOARD>) 0.2 and p(<SCREEN>) 0.8 (every other token -100); everything else it is sure of (one-hot x 100).
class ShyKeyModel : public ShapedModel {
 public:
  using ShapedModel::ShapedModel;

 private:
  std::vector<float> shape(std::vector<float> l) override {
    for (auto& x : l) x *= 100;
    const auto& v = ids().vocabulary();
    const auto& ctx = context();
    if (ctx.empty() || ctx.back() != v.id("<EVENT_START>") ||
        std::find(ctx.begin(), ctx.end(), v.id("<KEYBOARD>")) != ctx.end())
      return l;
    std::fill(l.begin(), l.end(), -100.0f);
    l[static_cast<size_t>(v.id("<KEYBOARD>"))] = static_cast<float>(std::log(0.2));
    l[static_cast<size_t>(v.id("<SCREEN>"))] = static_cast<float>(std::log(0.8));
    return l;
  }
};

// --key-bias adds logits to <KEYBOARD> where the type is chosen: at 0 the shy key is never emitted, at 2 (0.2 e^2 =
// 1.48 against 0.8) it is, as scripted. The trace records the model's own odds there, before the bias.
TEST(IdmLoop, KeyBiasTipsTheTypeDecisionAndTheTraceShowsTheOdds) {
  Fixture f;
  for (double bias : {0.0, 2.0}) {
    ShyKeyModel model(f.cfg(true));
    model.script_gap(1'100 * ms, {enc(model, data::Event::keyboard(1'010 * ms, 87, data::KeyAction::Press))});
    auto in = screens_at({1'100 * ms, 1'150 * ms});
    idm::LabelConfig lc;
    lc.key_bias = bias;
    idm::Labeler lab(model, lc);
    idm::LabelHooks hooks;
    hooks.trace_tokens = true;
    auto out = lab.run(in, nullptr, hooks);
    // the press, and its release added by the consistency checks at the end
    ASSERT_EQ(out.actions.size(), bias > 0 ? 2u : 0u) << bias;
    if (bias > 0) {
      EXPECT_EQ(out.actions[0].kind, data::EventKind::Keyboard);
      EXPECT_EQ(out.actions[0].vk, 87u);
      EXPECT_EQ(out.actions[0].action, data::KeyAction::Press);
      EXPECT_EQ(out.checks.keys_never_released, 1u);
    }
    ASSERT_EQ(out.gap_type_probs.size(), out.gap_tokens.size()) << bias;
    ASSERT_FALSE(out.gap_type_probs.empty());
    EXPECT_NEAR(out.gap_type_probs[0][0], 0.2, 1e-4) << bias;  // p(<KEYBOARD>)
    EXPECT_NEAR(out.gap_type_probs[0][1], 0.0, 1e-4) << bias;  // p(<MOUSE>)
    EXPECT_NEAR(out.gap_type_probs[0][2], 0.8, 1e-4) << bias;  // p(<SCREEN>)
  }
  // greedy constrained decoding only
  for (int k = 0; k < 2; ++k) {
    ShyKeyModel model(f.cfg(true));
    idm::LabelConfig lc;
    lc.key_bias = 1;
    if (k == 0) lc.decoding.temperature = 1;
    if (k == 1) lc.constrained = false;
    EXPECT_THROW(idm::Labeler(model, lc), std::invalid_argument) << k;
  }
}

TEST(IdmLoop, ScrollNeeds21TokensAndReferenceCompatHas20) {
  Fixture f;
  for (bool compat : {false, true}) {
    idm::ScriptedModel model(f.cfg(false));
    model.script_gap(50 * ms, {enc(model, data::Event::mouse(60 * ms, 0, 0, 0x400, 240))});
    model.script_gap(0, {enc(model, data::Event::mouse(10 * ms, 0, 0, 0x400, 240))});
    auto in = screens_at({0, 50 * ms, 100 * ms});
    if (compat) in.screens.erase(in.screens.begin());  // what open_*_input does with reference_compat
    idm::LabelConfig cfg;
    cfg.reference_compat = compat;
    idm::Labeler lab(model, cfg);
    auto out = lab.run(in);
    if (!compat) {
      ASSERT_EQ(out.actions.size(), 2u);
      EXPECT_EQ(out.actions[1].button_data, 240);
      EXPECT_EQ(out.actions[1].button_flags, 0x400u);
    } else {
      EXPECT_TRUE(out.actions.empty());
      EXPECT_EQ(out.stats.stop_token_limit, 1u);  // cut at 20 tokens: decode failure, end of gap
    }
  }
}

TEST(IdmLoop, DecodeFailuresEndTheGap) {
  Fixture f;
  idm::ScriptedModel model(f.cfg(false));
  const auto& v = model.ids().vocabulary();
  const int32_t S = v.id("<EVENT_START>"), E = v.id("<EVENT_END>");
  model.script_gap(0, {enc(model, data::Event::mouse(10 * ms, 1, 0)), {S, v.id("<MOUSE>"), v.id("<VK_3>"), E}});
  model.script_gap(50 * ms, {{S, v.id("<IMG_CONTEXT>")}});  // an image token: quirk 6, no crash
  model.script_gap(100 * ms, {{S, v.id("<KEYBOARD>"), v.id("<0>"), v.id("<1>"), v.id("<2>"), v.id("<VK_65>"), E}});
  auto in = screens_at({0, 50 * ms, 100 * ms, 150 * ms});
  idm::Labeler lab(model, reference_loop());
  auto out = lab.run(in);
  ASSERT_EQ(out.actions.size(), 1u);
  EXPECT_EQ(out.stats.stop_decode, 3u);
  EXPECT_EQ(out.stats.gaps, 3u);
}

// A scripted model whose logits at an event's type position, where it would say <SCREEN>, give
// <SCREEN> 1.0 and <KEYBOARD> 0.8, <MOUSE> 0.85 (p(SCREEN) 0.41 > p(MOUSE) 0.31, but p(any action)
// 0.59): only right after a screen (first_only), or at every type position.
class MassModel : public ShapedModel {
 public:
  MassModel(idm::ScriptedModelConfig c, bool first_only) : ShapedModel(std::move(c)), first_only_(first_only) {}

 private:
  bool first_only_;
  std::vector<float> shape(std::vector<float> l) override {
    const auto& v = ids().vocabulary();
    const int32_t S = v.id("<EVENT_START>"), screen = v.id("<SCREEN>");
    const auto& ctx = context();
    if (ctx.empty() || ctx.back() != S || l[static_cast<size_t>(screen)] < 1.0f) return l;
    if (first_only_) {  // the event before this one must be a screen
      size_t prev = ctx.size() - 1;
      while (prev-- > 0 && ctx[prev] != S) {
      }
      if (prev >= ctx.size() || ctx[prev + 1] != screen) return l;
    }
    l[static_cast<size_t>(v.id("<KEYBOARD>"))] = 0.8f;
    l[static_cast<size_t>(v.id("<MOUSE>"))] = 0.85f;
    return l;
  }
};

TEST(IdmLoop, ConstrainedDecodingKeepsAnActionWhoseDigitsMissTheGap) {
  Fixture f;
  for (bool constrained : {false, true}) {
    idm::ScriptedModel model(f.cfg(true));
    // format 3: the gap after 1.050 allows a + tau in [1.050, 1.100], i.e. a in [0.950, 1.000]; the
    // model's digits say 1.200 (too late): the reference loop stops, constrained decoding keeps the
    // action at the latest time that fits (hundreds '1' is allowed, then only 1.000 is left).
    model.script_gap(1'050 * ms, {enc(model, data::Event::mouse(1'200 * ms, 7, -3))});
    auto in = screens_at({1'000 * ms, 1'050 * ms, 1'100 * ms});
    idm::LabelConfig cfg;
    cfg.constrained = constrained;
    idm::Labeler lab(model, cfg);
    auto out = lab.run(in);
    if (!constrained) {
      EXPECT_TRUE(out.actions.empty());
      EXPECT_EQ(out.stats.stop_time, 1u);
    } else {
      ASSERT_EQ(out.actions.size(), 1u);
      EXPECT_EQ(out.actions[0].timestamp_ns, 1'000 * ms);
      EXPECT_EQ(out.actions[0].dx, 7);
      EXPECT_EQ(out.actions[0].dy, -3);
      EXPECT_EQ(out.stats.stop_time, 0u);
    }
  }
}

TEST(IdmLoop, ConstrainedDecodingWritesOnlyWellFormedEventsInsideTheirGaps) {
  Fixture f;
  auto c = f.cfg(true, 16);
  c.hash_policy = true;  // mouse moves, keys, clicks, scrolls, invalid tokens, early <SCREEN>s
  idm::ScriptedModel model(c);
  std::vector<int64_t> ts;
  for (int i = 0; i < 200; ++i) ts.push_back(9'000 * ms + i * 50 * ms);  // crosses the 10 s wrap
  auto in = screens_at(ts);
  idm::Labeler lab(model, {});
  idm::LabelHooks hooks;
  hooks.trace_tokens = true;
  auto out = lab.run(in, nullptr, hooks);
  const auto& v = model.ids().vocabulary();
  const std::vector<int32_t> stop = {v.id("<EVENT_START>"), v.id("<SCREEN>")};
  size_t decoded = 0;
  for (const auto& step : out.gap_tokens) {
    if (step == stop) continue;
    EXPECT_NO_THROW(model.ids().decode(step)) << model.ids().to_text(step);
    ++decoded;
  }
  EXPECT_GT(decoded, 100u);
  EXPECT_EQ(out.stats.stop_time, 0u);
  EXPECT_EQ(out.stats.stop_token_limit, 0u);
  EXPECT_EQ(out.stats.stop_decode + out.stats.no_time_left + out.stats.stop_action_limit, out.stats.gaps);
  // output times: tau before a time in [previous screen, next screen] (releases the consistency
  // checks add for keys never released come at the last screen)
  for (const auto& a : out.actions) {
    EXPECT_GE(a.timestamp_ns, ts.front() - 100 * ms);
    EXPECT_LE(a.timestamp_ns, ts.back());
  }
  EXPECT_GT(out.stats.actions, out.checks.keys_never_released + out.checks.buttons_never_released);
}

TEST(IdmLoop, ActionOrScreenIsDecidedOnTheMassOfAllActions) {
  Fixture f;
  for (bool constrained : {false, true}) {
    MassModel model(f.cfg(true), /*first_only=*/true);
    auto in = screens_at({0, 50 * ms, 100 * ms, 150 * ms});
    idm::LabelConfig cfg;
    cfg.constrained = constrained;
    idm::Labeler lab(model, cfg);
    auto out = lab.run(in);
    if (!constrained) {  // argmax: <SCREEN> every time
      EXPECT_EQ(out.stats.actions, 0u);
    } else {  // one mouse event per gap, chosen on p(any action) > p(<SCREEN>)
      EXPECT_EQ(out.stats.actions, 3u);
      EXPECT_EQ(out.stats.action_by_mass, 3u);
    }
  }
}

TEST(IdmLoop, TheWindowDefaultsToTheModelsTrainingLength) {
  // a window twice the training length made a probe model write malformed events (issue 25 item 0)
  Fixture f;
  auto c = f.cfg(true);
  c.training_seq_len = 256;
  idm::ScriptedModel trained(c);
  EXPECT_EQ(idm::Labeler(trained, {}).config().max_context_tokens, 256u);
  idm::LabelConfig explicit_window;
  explicit_window.max_context_tokens = 512;
  EXPECT_EQ(idm::Labeler(trained, explicit_window).config().max_context_tokens, 512u);
  idm::LabelConfig compat;
  compat.reference_compat = true;  // the reference's 2048
  EXPECT_EQ(idm::Labeler(trained, compat).config().max_context_tokens, 2048u);
  idm::ScriptedModel unknown(f.cfg(true));
  EXPECT_EQ(idm::Labeler(unknown, {}).config().max_context_tokens, 2048u);
}

TEST(IdmLoop, AGapEndsAfterMaxActionsPerGap) {
  Fixture f;
  MassModel model(f.cfg(true), /*first_only=*/false);  // an action at every step, all at the same time
  auto in = screens_at({0, 50 * ms, 100 * ms});
  idm::LabelConfig cfg;
  cfg.max_actions_per_gap = 5;
  idm::Labeler lab(model, cfg);
  auto out = lab.run(in);
  EXPECT_EQ(out.stats.actions, 10u);
  EXPECT_EQ(out.stats.stop_action_limit, 2u);
}

TEST(IdmLoop, ExactModeEqualsRecomputationTokenForToken) {
  Fixture f;
  for (bool constrained : {false, true}) {
    SCOPED_TRACE(constrained ? "constrained" : "reference loop");
    std::vector<std::vector<int32_t>> traces[3];
    std::vector<data::Event> actions[3];
    uint64_t prefills[3];
    std::vector<int64_t> ts;
    for (int i = 0; i < 400; ++i) ts.push_back(9'000 * ms + i * 50 * ms);  // crosses the 10 s wrap
    const CacheMode modes[3] = {CacheMode::Recompute, CacheMode::Exact, CacheMode::Fast};
    for (int m = 0; m < 3; ++m) {
      auto c = f.cfg(true, 16);
      c.hash_policy = true;
      idm::ScriptedModel model(c);
      idm::LabelConfig cfg;
      cfg.constrained = constrained;
      cfg.mode = modes[m];
      cfg.max_context_tokens = 256;  // trims all the time
      idm::Labeler lab(model, cfg);
      auto in = screens_at(ts);
      idm::LabelHooks hooks;
      hooks.trace_tokens = true;
      auto out = lab.run(in, nullptr, hooks);
      traces[m] = out.gap_tokens;
      actions[m] = out.actions;
      prefills[m] = model.prefills;
      if (m == 0) {
        EXPECT_GT(out.stats.actions, 300u);
        if (constrained) {
          EXPECT_EQ(out.stats.stop_time, 0u);  // every timestamp is chosen inside its gap
        } else {
          EXPECT_GT(out.stats.stop_time, 10u);
        }
        EXPECT_GT(out.stats.stop_decode, constrained ? 10u : 100u);
      }
    }
    EXPECT_EQ(traces[1], traces[0]);
    EXPECT_EQ(actions[1], actions[0]);
    EXPECT_LT(prefills[1], prefills[0]);
    // a position-independent model sees the same window contents after evictions, so fast mode too
    EXPECT_EQ(traces[2], traces[0]);
    EXPECT_LT(prefills[2], 3u);
  }
}

TEST(IdmLoop, FastModeKeepsPositionsAndChunkedTrimsFewerTimes) {
  Fixture f;
  std::vector<int64_t> ts;
  for (int i = 0; i < 200; ++i) ts.push_back(i * 50 * ms);
  auto run = [&](CacheMode mode, bool evict, size_t max_pos, uint64_t* prefills, uint64_t* evictions) {
    auto c = f.cfg(true, 16);
    c.hash_policy = true;
    c.hash_positions = true;
    c.supports_evict = evict;
    c.max_positions = max_pos;
    idm::ScriptedModel model(c);
    idm::LabelConfig cfg;
    cfg.mode = mode;
    cfg.max_context_tokens = 256;
    cfg.trim_chunk = 100;
    idm::Labeler lab(model, cfg);
    auto in = screens_at(ts);
    auto out = lab.run(in);
    *prefills = model.prefills, *evictions = model.evictions;
    return out;
  };
  uint64_t p0, e0, p1, e1, p2, e2, p3, e3;
  auto exact = run(CacheMode::Exact, true, 0, &p0, &e0);
  auto fast = run(CacheMode::Fast, true, 0, &p1, &e1);
  auto fallback = run(CacheMode::Fast, false, 0, &p2, &e2);  // no evict_front: prefill instead
  auto capped = run(CacheMode::Fast, true, 1000, &p3, &e3);  // re-prefill before passing max_positions
  EXPECT_EQ(p1, 1u);
  EXPECT_GT(e1, 50u);
  EXPECT_EQ(fallback.gap_tokens, exact.gap_tokens);
  EXPECT_EQ(fallback.actions, exact.actions);
  EXPECT_GT(p3, 3u);
  uint64_t pc, ec;
  auto chunked = run(CacheMode::Chunked, true, 0, &pc, &ec);
  EXPECT_LT(pc, p0 / 2);
  EXPECT_GT(chunked.stats.actions, 0u);
}

TEST(IdmLoop, ConsistencyChecks) {
  using data::Event;
  using data::KeyAction;
  std::vector<Event> a = {
      Event::keyboard(1, 65, KeyAction::Release),  // without press: dropped
      Event::keyboard(2, 65, KeyAction::Press),
      Event::keyboard(3, 65, KeyAction::Press),  // repeat: kept
      Event::keyboard(4, 0, KeyAction::Press),   // vk 0: dropped
      Event::keyboard(5, 66, KeyAction::Press),  // never released: release added
      Event::keyboard(6, 65, KeyAction::Release),
      Event::mouse(7, 0, 0, 0x2),           // LEFT_UP without DOWN: nothing left, dropped
      Event::mouse(8, 5, 0, 0x2),           // LEFT_UP cleared, movement kept
      Event::mouse(9, 0, 0, 0x4),           // RIGHT_DOWN never released: RIGHT_UP added
      Event::mouse(10, 0, 0, 0, 120),       // wheel data without a wheel flag: data cleared -> empty, dropped
      Event::mouse(11, 0, 0, 0x400, 0),     // wheel flag without data: flag cleared -> empty, dropped
      Event::mouse(12, 0, 0, 0x400, -240),  // a real scroll: kept
  };
  auto rep = idm::check_consistency(a, 100);
  EXPECT_EQ(rep.release_without_press, 1u);
  EXPECT_EQ(rep.bad_vk, 1u);
  EXPECT_EQ(rep.keys_never_released, 1u);
  EXPECT_EQ(rep.button_up_without_down, 2u);
  EXPECT_EQ(rep.buttons_never_released, 1u);
  EXPECT_EQ(rep.scroll_fixed, 2u);
  EXPECT_EQ(rep.emptied_dropped, 3u);
  ASSERT_EQ(a.size(), 9u);  // 12 - 5 dropped + 2 releases added
  EXPECT_EQ(a[4].timestamp_ns, 8);
  EXPECT_EQ(a[4].button_flags, 0u);
  EXPECT_EQ(a[4].dx, 5);
  EXPECT_EQ(a[6], Event::mouse(12, 0, 0, 0x400, -240));
  EXPECT_EQ(a[7], Event::keyboard(100, 66, KeyAction::Release));
  EXPECT_EQ(a[8], Event::mouse(100, 0, 0, 0x8));
}

TEST(IdmLoop, ModelConfigMismatchIsAnError) {
  Fixture f;
  auto c = f.cfg(true);
  idm::ScriptedModel good(c);
  struct Small : idm::ScriptedModel {
    using ScriptedModel::ScriptedModel;
    int vocab_size() const override { return 10; }
  } small(c);
  EXPECT_THROW(idm::Labeler(small, {}), std::runtime_error);
  c.vocab_path = f.dir.file("missing.json");
  EXPECT_THROW(idm::ScriptedModel{c}, std::runtime_error);
}

TEST(IdmLabel, RealVideoToOwaMcapThatReadersAccept) {
  Fixture f;
  // 3 s of 30 fps video in an mkv: screens on the 20 Hz grid with played-at selection
  auto video = idm_test::pattern_video();
  auto c = f.cfg(true);
  c.hash_policy = true;
  idm::ScriptedModel model(c);
  idm::LabelConfig cfg;
  auto in = idm::open_input(video, model.image_size(), cfg);
  ASSERT_EQ(in.screens.size(), 60u);
  EXPECT_EQ(in.screens[1].timestamp_ns, 50 * ms);
  idm::Labeler lab(model, cfg);
  auto out = lab.run(in);
  EXPECT_EQ(out.stats.frames_failed, 0u);
  EXPECT_EQ(out.stats.frames_encoded, 60u);
  EXPECT_GT(out.actions.size(), 20u);
  // the output beside a copy of the video: relative uri
  fs::copy_file(video, f.dir.file("v.mkv"));
  auto in2 = idm::open_input(f.dir.file("v.mkv"), model.image_size(), cfg);
  const std::string path = f.dir.file("out/labels.mcap");
  idm::OutputMetadata meta;
  meta.values = {{"model", "scripted"}, {"tau_ns", "100000000"}};
  idm::write_label_mcap(path, in2, out, meta);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  auto rep = mcap_tools::doctor(path);
  EXPECT_TRUE(rep.ok());
  owa::Reader r(path);
  size_t screens = 0, actions = 0;
  owa::McapMessage m;
  auto cur = r.messages();
  uint64_t last = 0;
  while (cur.next(m)) {
    EXPECT_GE(m.log_time, last);
    last = m.log_time;
    if (m.topic == "screen") {
      auto s = m.as<owa::ScreenCaptured>();
      EXPECT_EQ(s.media_ref->uri, "../v.mkv");
      ++screens;
    } else {
      ++actions;
      if (m.topic == "mouse/raw") {
        EXPECT_GE(m.as<owa::RawMouseEvent>().button_data, 0);  // USHORT
      }
    }
  }
  EXPECT_EQ(screens, 60u);
  EXPECT_EQ(actions, out.actions.size());
  auto md = r.metadata();
  ASSERT_EQ(md.size(), 1u);
  EXPECT_EQ(md[0].name, "d2e/idm_label");
  // owl mcap doctor and @mcap/core
  auto doc = d2e_test::run_owl("mcap doctor " + path);
  EXPECT_EQ(doc.rc, 0) << doc.out;
  const std::string nm = std::string(D2E_SOURCE_DIR) + "/tests/interop/node_modules";
  if (std::system("node --version > /dev/null 2>&1") == 0 && fs::exists(nm + "/@mcap/core")) {
    auto js = d2e_test::run_program("node " + std::string(D2E_SOURCE_DIR) + "/tests/owa/owamcap_check.cjs " + nm + " " +
                                    path + " 2>&1");
    EXPECT_EQ(js.rc, 0) << js.out;
  } else {
    std::fprintf(stderr, "note: node/@mcap/core missing: TypeScript check skipped\n");
  }
  // and it scores against itself perfectly through owl idm eval
  auto ev = d2e_test::run_owl("idm eval " + path + " " + path + " --json");
  EXPECT_EQ(ev.rc, 0) << ev.out;
  EXPECT_NE(ev.out.find("\"key_accuracy\": 1.0"), std::string::npos) << ev.out;
}

TEST(IdmLabel, ReferenceCompatDropsTheFirstFrameAndBadVideosAreErrors) {
  Fixture f;
  auto video = idm_test::test_video("pattern_2s_25fps.webm", 2, 25, "-c:v libvpx-vp9 -deadline realtime -b:v 200k");
  idm::LabelConfig cfg;
  cfg.reference_compat = true;
  auto in = idm::open_input(video, 32, cfg);
  ASSERT_EQ(in.screens.size(), 39u);
  EXPECT_EQ(in.screens[0].timestamp_ns, 50 * ms);
  std::ofstream(f.dir.file("empty.mp4")) << "";
  std::ofstream(f.dir.file("junk.mp4")) << "not a video";
  for (auto* name : {"empty.mp4", "junk.mp4", "nothing.mp4"}) {
    try {
      idm::open_input(f.dir.file(name), 32, {});
      ADD_FAILURE() << name;
    } catch (const d2e::Error& e) {  // the error root, naming the file
      EXPECT_EQ(e.file(), f.dir.file(name));
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
  {
    McapBuilder b(f.dir.file("noscreen.mcap"));
    b.key(0, true, 65);
  }
  try {
    idm::open_input(f.dir.file("noscreen.mcap"), 32, {});
    ADD_FAILURE();
  } catch (const d2e::Error& e) {
    EXPECT_EQ(e.reason(), "no 'screen' messages (nothing to label)");
    EXPECT_NE(std::string(e.what()).find("noscreen.mcap: no 'screen'"), std::string::npos) << e.what();
  }
}

TEST(IdmLabel, McapInputAndFewShotPrefix) {
  Fixture f;
  auto video = idm_test::pattern_video();
  fs::copy_file(video, f.dir.file("rec.mkv"));
  const int64_t base = 1'750'000'000'000'000'000;
  {
    McapBuilder b(f.dir.file("rec.mcap"));
    for (int64_t i = 0; i < 90; ++i) {  // 30 Hz capture: dropped to 20 Hz
      b.screen(base + i * 33'333'333, i * 33'333'333, "rec.mkv");
      if (i % 10 == 3) b.key(base + i * 33'333'333 + 1000, true, 87);
      if (i % 10 == 6) b.key(base + i * 33'333'333 + 1000, false, 87);
    }
  }
  auto c = f.cfg(true, 8);
  c.hash_policy = true;
  idm::ScriptedModel model(c);
  model.record_contexts = true;
  idm::LabelConfig cfg;
  auto in = idm::open_input(f.dir.file("rec.mcap"), model.image_size(), cfg);
  EXPECT_EQ(in.screens.size(), 45u);  // of 30 Hz frames, every 2nd is >= 50 ms after the last kept one
  EXPECT_EQ(in.screens[0].timestamp_ns, base);
  idm::Labeler lab(model, cfg);
  auto prefix = idm::load_prefix(f.dir.file("rec.mcap"), model, lab.ids(), 200);
  ASSERT_FALSE(prefix.events.empty());
  size_t prefix_tokens = 0;
  for (auto& e : prefix.events) prefix_tokens += lab.ids().token_count(e);
  EXPECT_LE(prefix_tokens, 200u);
  EXPECT_EQ(prefix.events.front().kind, data::EventKind::Screen);
  auto out = lab.run(in, &prefix);
  // the first context the model saw starts with the prefix, which never reaches the output
  ASSERT_FALSE(model.contexts.empty());
  EXPECT_GE(model.contexts.front().size(), prefix_tokens);
  // the first generation step sees the prefix and the first screen
  EXPECT_EQ(model.contexts.front().size(), prefix_tokens + lab.ids().token_count(data::Event::screen(0, 0, 0)));
  EXPECT_EQ(out.screens.size(), in.screens.size());
  for (auto& a : out.actions) EXPECT_GE(a.timestamp_ns, base - 200 * ms);
}

#include "idm/label_batch.hpp"

TEST(IdmLabelBatch, ShardsSkipCompleteOutputsAndSurviveBadInputs) {
  Fixture f;
  auto video = idm_test::pattern_video();
  fs::create_directories(f.dir.path / "in/sub");
  fs::copy_file(video, f.dir.file("in/a.mkv"));
  fs::copy_file(video, f.dir.file("in/sub/b.mkv"));
  std::ofstream(f.dir.file("in/c.mp4")) << "not a video";
  auto c = f.cfg(true);
  c.hash_policy = true;
  idm::ScriptedModel model(c);
  idm::BatchOptions o;
  o.inputs = {f.dir.file("in")};
  o.output = f.dir.file("out");
  o.progress = false;
  o.config.max_duration_s = 1.0;
  size_t labeled = 0, failed = 0;
  for (unsigned s = 0; s < 2; ++s) {
    o.shard_index = s, o.shard_count = 2;
    auto r = idm::label_batch(model, o);
    labeled += r.labeled, failed += r.failed;
  }
  EXPECT_EQ(labeled, 2u);
  EXPECT_EQ(failed, 1u);
  EXPECT_TRUE(idm::output_complete(f.dir.file("out/a.mcap")));
  EXPECT_TRUE(idm::output_complete(f.dir.file("out/sub/b.mcap")));
  EXPECT_FALSE(fs::exists(f.dir.file("out/c.mcap")));
  owa::Reader r(f.dir.file("out/sub/b.mcap"));
  auto md = r.metadata();
  ASSERT_EQ(md.size(), 1u);
  EXPECT_EQ(md[0].metadata.at("cache_mode"), "exact");
  EXPECT_EQ(md[0].metadata.at("tau_ns"), "100000000");
  EXPECT_EQ(md[0].metadata.at("max_duration_s"), "1");
  EXPECT_TRUE(md[0].metadata.count("label_config_hash"));
  // a rerun skips what is complete and retries a damaged output
  std::ofstream(f.dir.file("out/a.mcap"), std::ios::trunc) << "truncated";
  o.shard_index = 0, o.shard_count = 1;
  auto again = idm::label_batch(model, o);
  EXPECT_EQ(again.skipped, 1u);
  EXPECT_EQ(again.labeled, 1u);
  EXPECT_EQ(again.failed, 1u);
  EXPECT_TRUE(idm::output_complete(f.dir.file("out/a.mcap")));
}

TEST(IdmLabelBatch, TraceListsEveryGenerationStepByTokenName) {
  Fixture f;
  auto video = idm_test::pattern_video();
  auto c = f.cfg(true);
  c.hash_policy = true;
  idm::ScriptedModel model(c);
  idm::BatchOptions o;
  o.inputs = {video};
  o.output = f.dir.file("t.mcap");
  o.progress = false;
  o.trace = true;
  o.config.max_duration_s = 1.0;
  auto r = idm::label_batch(model, o);
  ASSERT_EQ(r.labeled, 1u);
  const auto& st = r.items[0].stats;
  std::ifstream in(f.dir.file("t.trace.txt"));
  ASSERT_TRUE(in) << "no trace file";
  std::string line;
  std::getline(in, line);
  EXPECT_NE(line.find(std::to_string(st.gaps) + " gaps"), std::string::npos) << line;
  std::getline(in, line);
  EXPECT_EQ(line.rfind("# after '  # ': the model's p(<KEYBOARD>) p(<MOUSE>) p(<SCREEN>)", 0), 0u) << line;
  size_t steps = 0, screens = 0;
  while (std::getline(in, line)) {
    ++steps;
    EXPECT_EQ(line.rfind("<EVENT_START>", 0), 0u) << line;
    // the step's tokens, then (constrained decoding) the type odds, three probabilities
    const size_t odds = line.find("  # ");
    ASSERT_NE(odds, std::string::npos) << line;
    std::istringstream ps(line.substr(odds + 4));
    double pk = -1, pm = -1, psc = -1;
    ps >> pk >> pm >> psc;
    EXPECT_TRUE(pk >= 0 && pm >= 0 && psc >= 0 && pk + pm + psc <= 1.001) << line;
    if (line.substr(0, odds) == "<EVENT_START> <SCREEN>") ++screens;
  }
  // every step either became an action or ended its gap
  EXPECT_EQ(steps, st.actions + st.stop_decode + st.stop_time + st.stop_token_limit);
  EXPECT_GT(st.actions, 0u);
  EXPECT_GT(screens, 0u);
  // without --trace there is none
  o.trace = false;
  o.output = f.dir.file("u.mcap");
  idm::label_batch(model, o);
  EXPECT_FALSE(fs::exists(f.dir.file("u.trace.txt")));
}

TEST(IdmLabelBatch, ShardFromEnvironment) {
  unsigned i = 9, n = 9;
  ::unsetenv("SLURM_ARRAY_TASK_ID"), ::unsetenv("JOB_COMPLETION_INDEX"), ::unsetenv("SLURM_ARRAY_TASK_MIN");
  EXPECT_FALSE(idm::shard_from_env(i, n));
  ::setenv("SLURM_ARRAY_TASK_ID", "3", 1);
  ::setenv("SLURM_ARRAY_TASK_COUNT", "4", 1);
  ASSERT_TRUE(idm::shard_from_env(i, n));
  EXPECT_EQ(i, 3u);
  EXPECT_EQ(n, 4u);
  ::setenv("SLURM_ARRAY_TASK_MIN", "1", 1);  // --array=1-4
  ::setenv("SLURM_ARRAY_TASK_ID", "4", 1);
  ASSERT_TRUE(idm::shard_from_env(i, n));
  EXPECT_EQ(i, 3u);
  ::unsetenv("SLURM_ARRAY_TASK_ID"), ::unsetenv("SLURM_ARRAY_TASK_COUNT"), ::unsetenv("SLURM_ARRAY_TASK_MIN");
  ::setenv("JOB_COMPLETION_INDEX", "2", 1);
  EXPECT_THROW(idm::shard_from_env(i, n), std::invalid_argument);  // no count
  ASSERT_TRUE(idm::shard_from_env(i, n, 5));
  EXPECT_EQ(i, 2u);
  EXPECT_EQ(n, 5u);
  ::unsetenv("JOB_COMPLETION_INDEX");
  idm::parse_shard("1/3", i, n);
  EXPECT_EQ(i, 1u);
  EXPECT_THROW(idm::parse_shard("3/3", i, n), std::invalid_argument);
  EXPECT_THROW(idm::parse_shard("x", i, n), std::invalid_argument);
}
