// FSL packing, NEP-tau ordering and the on-disk dataset (owa-data.md §4).
#include "data/fsl.hpp"

#include "data/fsl_dataset.hpp"
#include "data/synthetic.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>
#include <sstream>

using namespace d2e;
using namespace data;
namespace fs = std::filesystem;

namespace {

// Small image blocks keep the sequences readable: screen = 6 + 4 tokens.
FactorizedEncoder small_encoder() {
  return FactorizedEncoder(ImageTokenConfig{"<img>", "<IMG_CONTEXT>", 4, "</img>", "<fake_image_placeholder>"});
}

int64_t ms(double v) { return static_cast<int64_t>(v * 1'000'000 + 0.5); }

std::string temp_dir(const std::string& name) {
  fs::path p = fs::path(D2E_BINARY_DIR) / "test-output" / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

std::vector<int64_t> order_timestamps(const std::vector<Episode>& eps, const FslPlan& plan, const PackedSequence& s) {
  std::vector<int64_t> out;
  for (uint32_t i : plan.events_of(s)) out.push_back(eps[s.episode].events[i].timestamp_ns);
  return out;
}

}  // namespace

TEST(NepTau, WorkedExampleOfTheSpec) {
  // S1.000 M1.010 S1.050 K1.060 S1.100 S1.150 M1.160 S1.200 with tau = 100 ms ->
  // S1.000 S1.050 S1.100 M(1.010) S1.150 K(1.060) S1.200 M(1.160)
  Episode ep;
  ep.path = "e";
  uint32_t u = ep.intern_uri("e.mkv");
  ep.events = {Event::screen(ms(1000), u, 0), Event::mouse(ms(1010), 1, 2),
               Event::screen(ms(1050), u, 1), Event::keyboard(ms(1060), 65, KeyAction::Press),
               Event::screen(ms(1100), u, 2), Event::screen(ms(1150), u, 3),
               Event::mouse(ms(1160), -1, 0), Event::screen(ms(1200), u, 4)};
  std::vector<Episode> eps = {ep};
  FslConfig cfg;
  cfg.seq_len = 4096;
  cfg.tau_ns = 100'000'000;
  auto enc = small_encoder();
  FslPlan plan = plan_fsl(eps, enc, cfg);
  ASSERT_EQ(plan.sequences.size(), 1u);
  EXPECT_EQ(order_timestamps(eps, plan, plan.sequences[0]),
            (std::vector<int64_t>{ms(1000), ms(1050), ms(1100), ms(1010), ms(1150), ms(1060), ms(1200), ms(1160)}));
  // Frames in token order.
  auto frames = sequence_frames(eps, plan, plan.sequences[0]);
  ASSERT_EQ(frames.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(frames[i].pts_ns, i);
  // The actions keep their true timestamps in the tokens (wrapped to the 10 s window).
  Vocabulary v = enc.make_vocabulary();
  FactorizedIds ids(enc, v);
  std::vector<int32_t> tok(cfg.seq_len);
  std::vector<uint8_t> mask(cfg.seq_len);
  fill_fsl(eps, plan, ids, tok.data(), mask.data());
  auto n = plan.sequences[0].num_tokens;
  auto dec = ids.decode_sequence(std::span(tok).subspan(0, n));
  ASSERT_EQ(dec.events.size(), 8u);
  EXPECT_EQ(dec.events[3].kind, EventKind::MouseRaw);
  EXPECT_EQ(dec.events[3].timestamp_ns, wrap_timestamp(ms(1010)));
  EXPECT_EQ(dec.events[5].timestamp_ns, wrap_timestamp(ms(1060)));
  // tau = 0 keeps the original order.
  cfg.tau_ns = 0;
  FslPlan p0 = plan_fsl(eps, enc, cfg);
  std::vector<int64_t> orig;
  for (auto& e : ep.events) orig.push_back(e.timestamp_ns);
  EXPECT_EQ(order_timestamps(eps, p0, p0.sequences[0]), orig);
}

TEST(NepTau, MatchesAStableSortByShiftedTimeIncludingTies) {
  std::mt19937_64 rng(99);
  auto enc = small_encoder();
  for (int64_t tau : {int64_t{0}, ms(50), ms(100), ms(150), ms(200)}) {
    for (int trial = 0; trial < 50; ++trial) {
      Episode ep;
      ep.path = "e";
      int64_t t = 1'700'000'000'000'000'000;
      for (int i = 0; i < 200; ++i) {
        t += static_cast<int64_t>(rng() % 3) * 25'000'000;  // many exact ties, and ties after shifting
        switch (rng() % 3) {
          case 0: ep.events.push_back(Event::screen(t, 0, t)); break;
          case 1: ep.events.push_back(Event::mouse(t, 1, 1)); break;
          default: ep.events.push_back(Event::keyboard(t, 1, KeyAction::Release)); break;
        }
      }
      ep.uris = {"x.mkv"};
      std::vector<Episode> eps = {ep};
      FslConfig cfg;
      cfg.seq_len = 1 + static_cast<int32_t>(rng() % 600) + 30;
      cfg.tau_ns = tau;
      cfg.nep_scope = NepScope::Sequence;  // the reference's
      FslPlan plan = plan_fsl(eps, enc, cfg);
      size_t next = 0;
      for (const auto& s : plan.sequences) {
        // Membership is a contiguous run of the original events ...
        std::vector<uint32_t> members(plan.events_of(s).begin(), plan.events_of(s).end());
        std::vector<uint32_t> sorted = members;
        std::sort(sorted.begin(), sorted.end());
        for (size_t k = 0; k < sorted.size(); ++k) ASSERT_EQ(sorted[k], next + k);
        next += sorted.size();
        // ... in the order of sorted((ts + tau*is_action, index)).
        std::vector<uint32_t> want = sorted;
        std::stable_sort(want.begin(), want.end(), [&](uint32_t a, uint32_t b) {
          auto key = [&](uint32_t i) { return ep.events[i].timestamp_ns + (ep.events[i].is_action() ? tau : 0); };
          return key(a) < key(b);
        });
        ASSERT_EQ(members, want) << "tau " << tau << " trial " << trial;
      }
      ASSERT_EQ(next, ep.events.size());
    }
  }
}

TEST(NepTau, EpisodeScopePacksTheEpisodesOrderInContiguousRuns) {
  std::mt19937_64 rng(7);
  auto enc = small_encoder();
  for (int64_t tau : {int64_t{0}, ms(50), ms(100), ms(200)}) {
    for (int trial = 0; trial < 30; ++trial) {
      Episode ep;
      ep.path = "e";
      ep.uris = {"x.mkv"};
      int64_t t = 1'700'000'000'000'000'000;
      for (int i = 0; i < 300; ++i) {
        t += static_cast<int64_t>(rng() % 3) * 25'000'000;
        switch (rng() % 3) {
          case 0: ep.events.push_back(Event::screen(t, 0, t)); break;
          case 1: ep.events.push_back(Event::mouse(t, 1, 1)); break;
          default: ep.events.push_back(Event::keyboard(t, 1, KeyAction::Press)); break;
        }
      }
      if (trial % 5 == 4) std::swap(ep.events[10], ep.events[200]);  // unsorted input: the stable-sort path
      std::vector<uint32_t> want(ep.events.size());
      std::iota(want.begin(), want.end(), 0u);
      std::stable_sort(want.begin(), want.end(), [&](uint32_t a, uint32_t b) {
        auto key = [&](uint32_t i) { return ep.events[i].timestamp_ns + (ep.events[i].is_action() ? tau : 0); };
        return key(a) < key(b);
      });
      std::vector<Episode> eps = {ep};
      FslConfig cfg;  // episode scope is the default
      cfg.seq_len = 1 + static_cast<int32_t>(rng() % 600) + 30;
      cfg.tau_ns = tau;
      FslPlan plan = plan_fsl(eps, enc, cfg);
      // the sequences, concatenated, are the episode's NEP-tau order, each a contiguous run of it
      std::vector<uint32_t> got;
      for (const auto& s : plan.sequences) got.insert(got.end(), plan.events_of(s).begin(), plan.events_of(s).end());
      ASSERT_EQ(got, want) << "tau " << tau << " trial " << trial;
    }
  }
}

TEST(NepTau, EpisodeScopeKeepsActionsInTheFirstGapsOfEverySequence) {
  // A mouse event in every 50 ms gap, sequences of a few hundred tokens: with the reference's
  // per-sequence order every sequence but the first begins with tau of action-free gaps (their
  // actions went to the previous sequence); with episode scope they are where the labeler's window
  // has them.
  Episode ep;
  ep.path = "e";
  ep.uris = {"x.mkv"};
  const int64_t t0 = 1'700'000'000'000'000'000;
  for (int i = 0; i < 400; ++i) {
    ep.events.push_back(Event::screen(t0 + i * ms(50), 0, i * ms(50)));
    ep.events.push_back(Event::mouse(t0 + i * ms(50) + ms(20), 3, -1));
  }
  std::vector<Episode> eps = {ep};
  auto enc = small_encoder();
  for (NepScope scope : {NepScope::Sequence, NepScope::Episode}) {
    FslConfig cfg;
    cfg.seq_len = 300;
    cfg.tau_ns = ms(100);
    cfg.nep_scope = scope;
    FslPlan plan = plan_fsl(eps, enc, cfg);
    ASSERT_GT(plan.sequences.size(), 5u);
    size_t with_early_action = 0;
    const size_t middle = plan.sequences.size() - 2;  // neither the first nor the last (the episode's tail)
    for (size_t k = 1; k + 1 < plan.sequences.size(); ++k) {
      // does an action follow the sequence's first screen (the first gap the model sees)?
      auto ev = plan.events_of(plan.sequences[k]);
      size_t j = 0;
      while (j < ev.size() && eps[0].events[ev[j]].is_action()) ++j;
      with_early_action += j + 1 < ev.size() && eps[0].events[ev[j + 1]].is_action();
    }
    if (scope == NepScope::Sequence) {
      EXPECT_EQ(with_early_action, 0u);
    } else {
      EXPECT_EQ(with_early_action, middle);
    }
  }
}

TEST(FslPacking, GreedyNeverSplitsPadsRightAndKeepsEpisodesApart) {
  auto eps = synthetic_episodes(20000, 7000, 5);  // 3 episodes
  ASSERT_EQ(eps.size(), 3u);
  FactorizedEncoder enc;  // 264-token screens
  Vocabulary v = enc.make_vocabulary();
  FactorizedIds ids(enc, v);
  FslConfig cfg;
  cfg.seq_len = 2048;
  FslPlan plan = plan_fsl(eps, enc, cfg);
  std::vector<int32_t> tok(plan.sequences.size() * cfg.seq_len);
  std::vector<uint8_t> mask(tok.size());
  fill_fsl(eps, plan, ids, tok.data(), mask.data());
  uint64_t events = 0;
  for (size_t r = 0; r < plan.sequences.size(); ++r) {
    const auto& s = plan.sequences[r];
    uint32_t sum = 0;
    for (uint32_t i : plan.events_of(s)) sum += enc.token_count(eps[s.episode].events[i]);
    ASSERT_EQ(sum, s.num_tokens);
    ASSERT_LE(sum, 2048u);
    events += s.count;
    // Greedy: the next event of the same episode did not fit (episode scope: events are packed in
    // the episode's NEP-tau order, so the next one is the next sequence's first).
    if (r + 1 < plan.sequences.size() && plan.sequences[r + 1].episode == s.episode) {
      auto first_next = plan.events_of(plan.sequences[r + 1])[0];
      ASSERT_GT(sum + enc.token_count(eps[s.episode].events[first_next]), 2048u);
    }
    // Row: events back to back, then pad; mask 1...1 0...0.
    auto row = std::span(tok).subspan(r * 2048, 2048);
    auto m = std::span(mask).subspan(r * 2048, 2048);
    for (uint32_t k = 0; k < 2048; ++k) {
      ASSERT_EQ(m[k], k < sum ? 1 : 0);
      if (k >= sum) {
        ASSERT_EQ(row[k], v.pad_id());
      }
    }
    ASSERT_EQ(row[0], ids.start_id());
    ASSERT_EQ(row[sum - 1], ids.end_id());
    auto dec = ids.decode_sequence(row.subspan(0, sum));
    ASSERT_EQ(dec.events.size(), s.count);
  }
  EXPECT_EQ(events, 20000u);
  EXPECT_EQ(plan.total.events[0] + plan.total.events[1] + plan.total.events[2], 20000u);
  EXPECT_GT(plan.total.clamped_values, 0u);  // the synthetic flicks
  for (size_t e = 0; e < eps.size(); ++e) EXPECT_EQ(plan.sequences[plan.first_sequence[e]].episode, e);
}

TEST(FslPacking, OutputDoesNotDependOnTheThreadCount) {
  auto eps = synthetic_episodes(30000, 9000, 11);
  FactorizedEncoder enc;
  Vocabulary v = enc.make_vocabulary();
  FactorizedIds ids(enc, v);
  FslConfig cfg;
  cfg.seq_len = 4096;
  FslPlan plan = plan_fsl(eps, enc, cfg);
  size_t n = plan.sequences.size() * cfg.seq_len;
  std::vector<int32_t> t1(n), t3(n);
  std::vector<uint8_t> m1(n), m3(n);
  fill_fsl(eps, plan, ids, t1.data(), m1.data(), 1);
  fill_fsl(eps, plan, ids, t3.data(), m3.data(), 3);
  EXPECT_EQ(t1, t3);
  EXPECT_EQ(m1, m3);
}

TEST(FslPacking, SkipsTooLongEventsAndAppliesTheBadEventPolicy) {
  Episode ep;
  ep.path = "rec/a.mcap";
  ep.uris = {"a.mkv"};
  ep.events = {Event::screen(0, 0, 0), Event::mouse(10'000'000, 3, 4),
               Event::keyboard(20'000'000, 300, KeyAction::Press), Event::mouse(30'000'000, 0, 0, 0x400, 20 * 120),
               Event::mouse(40'000'000, 0, 0, 0x1000)};
  std::vector<Episode> eps = {ep};
  FactorizedEncoder enc;
  FslConfig cfg;
  cfg.seq_len = 100;  // a 264-token screen does not fit
  try {
    plan_fsl(eps, enc, cfg);
    FAIL() << "expected an error for vk 300";
  } catch (const InvalidInputError& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("rec/a.mcap"), std::string::npos) << msg;
    EXPECT_NE(msg.find("event 2"), std::string::npos) << msg;
    EXPECT_NE(msg.find("vk"), std::string::npos) << msg;
  }
  cfg.on_bad = BadEventPolicy::Skip;
  FslPlan plan = plan_fsl(eps, enc, cfg);
  EXPECT_EQ(plan.total.skipped_too_long, 1u);
  EXPECT_EQ(plan.total.skipped_bad[static_cast<int>(EncodeProblem::VkOutOfRange)], 1u);
  EXPECT_EQ(plan.total.skipped_bad[static_cast<int>(EncodeProblem::ScrollOutOfRange)], 1u);
  EXPECT_EQ(plan.total.skipped_bad[static_cast<int>(EncodeProblem::ButtonFlagsOutOfRange)], 1u);
  ASSERT_EQ(plan.sequences.size(), 1u);
  EXPECT_EQ(plan.sequences[0].count, 1u);
  // The image-less sequence is kept by default (reference behaviour) and dropped on request.
  cfg.drop_imageless = true;
  FslPlan dropped = plan_fsl(eps, enc, cfg);
  EXPECT_EQ(dropped.sequences.size(), 0u);
  EXPECT_EQ(dropped.total.dropped_imageless, 1u);
  cfg.tau_ns = -1;
  EXPECT_THROW(plan_fsl(eps, enc, cfg), data::Error);
}

TEST(FslDataset, WritesALayoutThatReadsBackAndNumpyLoads) {
  auto eps = synthetic_episodes(5000, 2000, 3);
  FactorizedEncoder enc;
  Vocabulary v = enc.make_vocabulary();
  FslConfig cfg;
  cfg.seq_len = 1024;
  cfg.threads = 2;
  std::string dir = temp_dir("fsl_dataset");
  FslBuildResult res = write_fsl_dataset(eps, enc, v, cfg, dir, "synthetic");
  FslDataset ds(dir);
  ASSERT_EQ(ds.size(), res.sequences);
  ASSERT_EQ(ds.seq_len(), 1024);
  FslPlan plan = plan_fsl(eps, enc, cfg);
  FactorizedIds ids(enc, ds.vocabulary());
  for (size_t r = 0; r < ds.size(); ++r) {
    const auto& info = ds.sequence(r);
    ASSERT_EQ(info.frames, sequence_frames(eps, plan, plan.sequences[r]));
    ASSERT_EQ(info.num_tokens, plan.sequences[r].num_tokens);
    auto dec = ids.decode_sequence(ds.tokens(r).subspan(0, info.num_tokens));
    size_t k = 0;
    for (uint32_t i : plan.events_of(plan.sequences[r])) {
      Event want = canonical_event(eps[info.episode].events[i]);
      Event got = dec.events[k++];
      ASSERT_EQ(got.kind, want.kind);
      ASSERT_EQ(wrap_timestamp(got.timestamp_ns), want.timestamp_ns);
      if (want.kind != EventKind::Screen) {
        got.timestamp_ns = want.timestamp_ns;
        ASSERT_EQ(got, want);
      }
    }
  }
  FslInspectStats st = inspect_fsl(ds);
  EXPECT_EQ(st.mismatches, 0u);
  EXPECT_EQ(st.events[0] + st.events[1] + st.events[2], 5000u);
  EXPECT_EQ(st.tokens + st.padding, ds.size() * 1024u);
  EXPECT_EQ(st.clamped_values, res.total.clamped_values);
  EXPECT_EQ(ds.episodes().size(), 3u);
  EXPECT_FALSE(fs::exists(dir + "/tokens.npy.tmp"));

  // numpy alone can load it (skipped where the system python has no numpy).
  if (std::system("/usr/bin/python3 -c 'import numpy' 2>/dev/null") != 0) GTEST_SKIP() << "python3-numpy not installed";
  std::string script = dir + "/check.py";
  {
    std::ofstream py(script);
    py << "import json, sys, numpy as np\n"
          "d = sys.argv[1]\n"
          "t = np.load(d + '/tokens.npy', mmap_mode='r'); m = np.load(d + '/attention_mask.npy', mmap_mode='r')\n"
          "meta = json.load(open(d + '/meta.json')); seqs = [json.loads(l) for l in open(d + '/sequences.jsonl')]\n"
          "vocab = {x['token']: x['id'] for x in json.load(open(d + '/vocab.json'))['tokens']}\n"
          "assert t.dtype == np.int32 and m.dtype == np.uint8, (t.dtype, m.dtype)\n"
          "assert t.shape == (meta['num_sequences'], meta['seq_len']) == m.shape\n"
          "assert len(seqs) == t.shape[0]\n"
          "for i, s in enumerate(seqs):\n"
          "    assert int(m[i].sum()) == s['num_tokens']\n"
          "    assert int((t[i, :s['num_tokens']] == vocab['<SCREEN>']).sum()) == len(s['frames'])\n"
          "    assert (t[i, s['num_tokens']:] == meta['pad_token_id']).all()\n"
          "print('numpy ok', t.shape)\n";
  }
  EXPECT_EQ(std::system(("/usr/bin/python3 " + script + " " + dir).c_str()), 0);
}

TEST(EventsJsonl, ParsesWritesAndReportsErrorsWithLineNumbers) {
  std::istringstream in(
      "# comment\n"
      "{\"episode\":\"b\",\"topic\":\"keyboard\",\"timestamp_ns\":5,\"vk\":65,\"event_type\":\"press\"}\n"
      "{\"episode\":\"a\",\"topic\":\"screen\",\"timestamp\":7,\"media_ref\":{\"uri\":\"a.mkv\",\"pts_ns\":3}}\n"
      "\n"
      "{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":6,\"last_x\":-2,\"last_y\":4,\"button_flags\":1}\n");
  auto eps = parse_events_jsonl(in, "in.jsonl");
  ASSERT_EQ(eps.size(), 2u);
  EXPECT_EQ(eps[0].path, "a");  // sorted by path, events by timestamp
  ASSERT_EQ(eps[0].events.size(), 2u);
  EXPECT_EQ(eps[0].events[0], Event::mouse(6, -2, 4, 1, 0));
  EXPECT_EQ(eps[0].events[1], Event::screen(7, 0, 3));
  EXPECT_EQ(eps[0].uris[0], "a.mkv");
  EXPECT_EQ(eps[1].events[0], Event::keyboard(5, 65, KeyAction::Press));
  std::ostringstream out;
  write_events_jsonl(eps, out);
  std::istringstream again(out.str());
  auto eps2 = parse_events_jsonl(again, "again");
  ASSERT_EQ(eps2.size(), 2u);
  EXPECT_EQ(eps2[0].events, eps[0].events);
  EXPECT_EQ(eps2[1].events, eps[1].events);
  auto err = [](const std::string& text) {
    std::istringstream s(text);
    try {
      parse_events_jsonl(s, "x.jsonl");
    } catch (const InvalidInputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(err("{}\n{\"episode\":\"a\"").find("x.jsonl:1"), std::string::npos);
  EXPECT_NE(err("\n\n{not json").find("x.jsonl:3"), std::string::npos);
  EXPECT_NE(err("{\"episode\":\"a\",\"topic\":\"window\",\"timestamp_ns\":1}").find("unsupported topic"),
            std::string::npos);
  EXPECT_NE(err("{\"episode\":\"a\",\"topic\":\"keyboard\",\"timestamp_ns\":1,\"vk\":1,\"event_type\":\"hold\"}")
                .find("event_type"),
            std::string::npos);
  EXPECT_NE(err("{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":1,\"dx\":1}").find("\"dy\""),
            std::string::npos);
  EXPECT_NE(err("{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":1,\"dx\":1e3,\"dy\":0}").find("integer"),
            std::string::npos);
  EXPECT_NE(err("{\"episode\":\"a\",\"topic\":\"mouse/raw\",\"timestamp_ns\":1,\"dx\":99999999999,\"dy\":0}")
                .find("out of range"),
            std::string::npos);
}

// The hand parser scans strings 16 bytes at a time: an escape, a non-ASCII byte or the closing quote at
// every position of a long string gives what the general JSON parser gives.
TEST(EventsJsonl, LongStringsWithEscapesAndUnicodeAtEveryPosition) {
  for (size_t at = 0; at < 40; ++at) {
    for (const std::string& special :
         {std::string("\\\""), std::string("\\u00e9"), std::string("\xc3\xa9"), std::string("\\\\"), std::string("")}) {
      std::string name = std::string(at, 'x') + special + std::string(40 - at, 'y');
      std::string uri = std::string(at, 'u') + special + ".mkv";
      std::istringstream in("{\"episode\":\"" + name + "\",\"topic\":\"screen\",\"timestamp_ns\":1,\"uri\":\"" + uri +
                            "\",\"pts_ns\":2}\n");
      auto eps = parse_events_jsonl(in, "long.jsonl");
      ASSERT_EQ(eps.size(), 1u);
      EXPECT_EQ(eps[0].path, nlohmann::json::parse("\"" + name + "\"").get<std::string>()) << at << " " << special;
      ASSERT_EQ(eps[0].uris.size(), 1u);
      EXPECT_EQ(eps[0].uris[0], nlohmann::json::parse("\"" + uri + "\"").get<std::string>()) << at << " " << special;
      EXPECT_EQ(eps[0].events.at(0), Event::screen(1, 0, 2));
    }
  }
  // An unterminated long string is an error naming the line, not a read past the line.
  std::istringstream bad("{\"episode\":\"a\",\"topic\":\"screen\",\"timestamp_ns\":1,\"uri\":\"" +
                         std::string(50, 'z') + "\n{\"episode\":\"a\"}\n");
  EXPECT_THROW(parse_events_jsonl(bad, "bad.jsonl"), InvalidInputError);
}

TEST(Npy, RejectsCorruptFiles) {
  std::string dir = temp_dir("npy_bad");
  {
    std::ofstream f(dir + "/a.npy", std::ios::binary);
    f << "NOTNUMPY...........";
  }
  EXPECT_THROW(npy::Array{dir + "/a.npy"}, data::Error);
  EXPECT_THROW(npy::Array{dir + "/missing.npy"}, data::Error);
  {
    npy::Writer w(dir + "/b.npy", "<i4", {2, 3}, 4);
    auto* p = static_cast<int32_t*>(w.data());
    for (int i = 0; i < 6; ++i) p[i] = i * 10;
    w.commit();
  }
  npy::Array b(dir + "/b.npy");
  EXPECT_EQ(b.shape(), (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(b.as<int32_t>("<i4")[5], 50);
  EXPECT_THROW(b.as<uint8_t>("|u1"), data::Error);
  // Truncate the data: the shape no longer fits (refused when the file is opened; tests/data/npy_test.cpp).
  fs::resize_file(dir + "/b.npy", fs::file_size(dir + "/b.npy") - 8);
  EXPECT_THROW(npy::Array{dir + "/b.npy"}, data::Error);
  EXPECT_THROW(FslDataset{dir}, data::Error);  // not a dataset directory
}

// read_events_jsonl with threads > 1 reads a large file in chunks at once: same episodes, events, uri
// tables and first error as one thread, whichever chunk an episode, a uri or the bad line falls in.
TEST(EventsJsonl, ChunkedReadEqualsOneThreadIncludingTheFirstError) {
  std::string dir = temp_dir("chunked_read");
  std::string path = dir + "/events.jsonl";
  std::mt19937 rng(7);
  std::string text;
  size_t lines = 0;
  // ~26 MB: 3 chunks of at least 8 MB; episodes interleaved across the whole file, each with uris that
  // first appear in different chunks, timestamps slightly out of order, comments and blank lines.
  while (text.size() < (26u << 20)) {
    int ep = static_cast<int>(rng() % 7);
    int64_t ts = static_cast<int64_t>(lines) * 1000 - static_cast<int64_t>(rng() % 3000);
    std::string e = "\"episode\":\"ep" + std::to_string(ep) + "\"";
    switch (rng() % 5) {
      case 0:
        text += "{" + e + ",\"topic\":\"keyboard\",\"timestamp_ns\":" + std::to_string(ts) +
                ",\"vk\":" + std::to_string(rng() % 200) + ",\"event_type\":\"press\"}\n";
        break;
      case 1:
        text += "{" + e + ",\"topic\":\"mouse/raw\",\"timestamp_ns\":" + std::to_string(ts) +
                ",\"dx\":" + std::to_string(static_cast<int>(rng() % 50) - 25) + ",\"dy\":3}\n";
        break;
      case 2:  // the media_ref form goes through the general parser
        text += "{" + e + ",\"topic\":\"screen\",\"timestamp_ns\":" + std::to_string(ts) +
                ",\"media_ref\":{\"uri\":\"v" + std::to_string(lines / 200000) +
                ".mkv\",\"pts_ns\":" + std::to_string(ts) + "}}\n";
        break;
      case 3:
        text += "{" + e + ",\"topic\":\"screen\",\"timestamp_ns\":" + std::to_string(ts) + ",\"uri\":\"w" +
                std::to_string((lines / 150000) % 4) + ".mkv\",\"pts_ns\":" + std::to_string(ts) + "}\n";
        break;
      default: text += lines % 2 ? "\n" : "# comment\n"; break;
    }
    ++lines;
  }
  { std::ofstream(path, std::ios::binary) << text; }
  auto one = read_events_jsonl(path, nullptr, 1);
  for (unsigned threads : {2u, 3u, 8u}) {
    auto many = read_events_jsonl(path, nullptr, threads);
    ASSERT_EQ(many.size(), one.size()) << threads;
    for (size_t i = 0; i < one.size(); ++i) {
      EXPECT_EQ(many[i].path, one[i].path);
      EXPECT_EQ(many[i].uris, one[i].uris) << one[i].path << " threads " << threads;
      EXPECT_TRUE(many[i].events == one[i].events) << one[i].path << " threads " << threads;
    }
  }
  auto error_of = [&](unsigned threads) {
    try {
      read_events_jsonl(path, nullptr, threads);
    } catch (const InvalidInputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  // A bad line late in the file (in the last chunk), then an earlier one too (in a middle chunk).
  for (double where : {0.93, 0.41}) {
    size_t at = text.find('\n', static_cast<size_t>(text.size() * where)) + 1;
    size_t line = static_cast<size_t>(std::count(text.begin(), text.begin() + static_cast<long>(at), '\n')) + 1;
    text.insert(at,
                "{\"episode\":\"ep1\",\"topic\":\"keyboard\",\"timestamp_ns\":1,\"vk\":1,\"event_type\":\"hold\"}\n");
    { std::ofstream(path, std::ios::binary) << text; }
    std::string expected = error_of(1);
    EXPECT_NE(expected.find(path + ":" + std::to_string(line) + ":"), std::string::npos) << expected;
    for (unsigned threads : {2u, 5u}) EXPECT_EQ(error_of(threads), expected) << threads;
  }
  fs::remove_all(dir);
}
