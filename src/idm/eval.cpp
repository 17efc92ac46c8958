#include "idm/eval.hpp"

#include "owa/reader.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <limits>
#include <set>

namespace d2e::idm {

EvalTrack load_track(const std::string& path) {
  EvalTrack tr;
  tr.path = path;
  if (!std::filesystem::is_regular_file(path)) throw EvalError(fmt::format("{}: no such file", path));
  try {
    owa::Reader r(path);
    bool have_screen = false;
    int64_t first_log = 0;
    {
      auto cur = r.messages(owa::ReadFilter::only({"screen"}));
      owa::McapMessage m;
      if (cur.next(m)) {
        auto s = m.as<owa::ScreenCaptured>();
        if (!s.media_ref || !s.media_ref->pts_ns)
          throw EvalError(
              fmt::format("{}: the first screen message (log_time {}) has no media_ref.pts_ns", path, m.log_time));
        first_log = static_cast<int64_t>(m.log_time);
        tr.first_pts = *s.media_ref->pts_ns;
        have_screen = true;
      }
    }
    if (!have_screen)
      throw EvalError(fmt::format("{}: no 'screen' messages (a screen topic is needed for alignment)", path));
    const int64_t offset = first_log - tr.first_pts;
    tr.end_aligned = tr.first_pts + (static_cast<int64_t>(r.end_time()) - first_log);
    auto cur = r.messages(owa::ReadFilter::only({"screen", "keyboard", "mouse/raw"}));
    owa::McapMessage m;
    while (cur.next(m)) {
      EvalTrack::Ev e;
      e.t = static_cast<int64_t>(m.log_time) - offset;
      if (m.topic == "screen") {
        e.kind = 0;
      } else if (m.topic == "keyboard") {
        auto k = m.as<owa::KeyboardEvent>();
        e.kind = 1;
        e.press = k.event_type == owa::KeyEventType::Press;
        e.vk = static_cast<int32_t>(k.vk);
      } else {
        auto k = m.as<owa::RawMouseEvent>();
        e.kind = 2;
        e.button_flags = k.button_flags;
        if (k.button_flags == 0) {
          if (!k.is_relative())
            throw EvalError(
                fmt::format("{}: mouse/raw at log_time {} has us_flags {} (absolute movement; only relative "
                            "raw mouse movement can be scored)",
                            path, m.log_time, k.us_flags));
          e.dx = k.last_x;
          e.dy = k.last_y;
        }
        e.wheel_v = k.vertical_wheel();
        e.wheel_h = k.horizontal_wheel();
      }
      tr.events.push_back(e);
    }
  } catch (const EvalError&) {
    throw;
  } catch (const std::exception& ex) {
    std::string what = ex.what();
    if (what.find(path) == std::string::npos) what = path + ": " + what;
    throw EvalError(what);
  }
  std::stable_sort(tr.events.begin(), tr.events.end(), [](auto& a, auto& b) { return a.t < b.t; });
  return tr;
}

namespace {

BinnedTrack bin_track(const EvalTrack& tr, int64_t start, int64_t end, int64_t bin_ns, size_t n) {
  BinnedTrack b;
  b.sx.assign(n, 0), b.sy.assign(n, 0), b.moved.assign(n, 0);
  b.keys.resize(n), b.buttons.resize(n);
  b.wheel_v.assign(n, 0), b.wheel_h.assign(n, 0), b.wheeled.assign(n, 0);
  static const std::pair<int64_t, const char*> kButtons[] = {{0x001, "LEFT_DOWN"},   {0x002, "LEFT_UP"},
                                                             {0x004, "RIGHT_DOWN"},  {0x008, "RIGHT_UP"},
                                                             {0x010, "MIDDLE_DOWN"}, {0x020, "MIDDLE_UP"}};
  size_t bin = 0;
  for (auto& e : tr.events) {
    if (e.t < start) continue;
    if (e.t >= end) break;  // evaluate.py: an event at `end` stops binning
    while (bin + 1 < n && e.t >= start + static_cast<int64_t>(bin + 1) * bin_ns) ++bin;
    if (e.kind == 1) {
      b.keys[bin][fmt::format("{}_{}", e.press ? "press" : "release", e.vk)]++;
    } else if (e.kind == 2) {
      if (e.button_flags == 0) {
        b.sx[bin] += e.dx, b.sy[bin] += e.dy, b.moved[bin] = 1;
      } else {
        for (auto& [bit, name] : kButtons)
          if (e.button_flags & bit) b.buttons[bin][name]++;
        if (e.button_flags & 0xC00) {
          b.wheel_v[bin] += e.wheel_v, b.wheel_h[bin] += e.wheel_h, b.wheeled[bin] = 1;
        }
      }
    }
  }
  return b;
}

void score_labels(const std::map<std::string, int>& g, const std::map<std::string, int>& p, bool empty_correct,
                  uint64_t& hits, uint64_t& count) {
  if (g.empty() && p.empty()) {
    if (empty_correct) ++hits, ++count;
    return;
  }
  for (auto& [k, c] : g) {
    auto it = p.find(k);
    ++count;
    if (it != p.end() && it->second == c) ++hits;
  }
  for (auto& [k, c] : p)
    if (!g.count(k)) ++count;  // present only in the prediction: counts differ
}

template <class T>
void append_vec(std::vector<T>& a, const std::vector<T>& b) {
  a.insert(a.end(), b.begin(), b.end());
}

std::optional<double> ratio(uint64_t hits, uint64_t count) {
  if (count == 0) return std::nullopt;
  return static_cast<double>(hits) / static_cast<double>(count);
}

}  // namespace

void EvalSamples::append(const EvalSamples& o) {
  append_vec(px_gt, o.px_gt), append_vec(px_pred, o.px_pred), append_vec(py_gt, o.py_gt),
      append_vec(py_pred, o.py_pred);
  append_vec(ax_gt, o.ax_gt), append_vec(ax_pred, o.ax_pred), append_vec(ay_gt, o.ay_gt),
      append_vec(ay_pred, o.ay_pred);
  abs_gt_x += o.abs_gt_x, abs_gt_y += o.abs_gt_y, abs_pred_x += o.abs_pred_x, abs_pred_y += o.abs_pred_y;
  bins += o.bins;
  key_hits += o.key_hits, key_count += o.key_count, button_hits += o.button_hits, button_count += o.button_count;
  scroll_hits += o.scroll_hits, scroll_count += o.scroll_count;
  gt_acted += o.gt_acted, gt_acted_pred_acted += o.gt_acted_pred_acted, gt_idle += o.gt_idle,
      gt_idle_pred_acted += o.gt_idle_pred_acted;
}

std::optional<double> pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const size_t n = a.size();
  if (n < 2 || b.size() != n) return std::nullopt;
  double ma = 0, mb = 0;
  for (size_t i = 0; i < n; ++i) ma += a[i], mb += b[i];
  ma /= static_cast<double>(n), mb /= static_cast<double>(n);
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < n; ++i) {
    const double da = a[i] - ma, db = b[i] - mb;
    sab += da * db, saa += da * da, sbb += db * db;
  }
  if (saa == 0 || sbb == 0) return std::nullopt;  // NaN in numpy -> null
  double r = sab / std::sqrt(saa * sbb);
  return std::clamp(r, -1.0, 1.0);
}

std::optional<double> scale_ratio(double abs_gt, double abs_pred) {
  if (abs_pred == 0) return std::nullopt;
  const double q = abs_gt / abs_pred;
  if (q >= 1) return q;
  if (q == 0) return std::numeric_limits<double>::infinity();
  return 1.0 / q;
}

EvalMetrics metrics_from(const EvalSamples& s, const EvalOptions& opt) {
  EvalMetrics m;
  m.bin_size_ms = opt.bin_ms;
  m.empty_bins_as_correct = opt.empty_bins_as_correct;
  m.num_bins = s.bins;
  m.pearson_x = pearson(s.px_gt, s.px_pred);
  m.pearson_y = pearson(s.py_gt, s.py_pred);
  const double nb = s.bins ? static_cast<double>(s.bins) : 1.0;  // means, as evaluate.py divides them
  m.scale_ratio_x = scale_ratio(s.abs_gt_x / nb, s.abs_pred_x / nb);
  m.scale_ratio_y = scale_ratio(s.abs_gt_y / nb, s.abs_pred_y / nb);
  m.move_samples = s.px_gt.size();
  m.button_accuracy = ratio(s.button_hits, s.button_count);
  m.button_samples = s.button_count;
  m.key_accuracy = ratio(s.key_hits, s.key_count);
  m.key_samples = s.key_count;
  m.pearson_all_x = pearson(s.ax_gt, s.ax_pred);
  m.pearson_all_y = pearson(s.ay_gt, s.ay_pred);
  m.scroll_accuracy = ratio(s.scroll_hits, s.scroll_count);
  m.scroll_samples = s.scroll_count;
  m.acts_when_player_acted = ratio(s.gt_acted_pred_acted, s.gt_acted);
  m.acts_when_player_idle = ratio(s.gt_idle_pred_acted, s.gt_idle);
  m.player_acted_bins = s.gt_acted, m.player_idle_bins = s.gt_idle;
  return m;
}

PairResult evaluate_pair(const EvalTrack& gt, const EvalTrack& pred, const EvalOptions& opt) {
  if (opt.bin_ms <= 0) throw std::invalid_argument("bin size must be positive");
  PairResult res;
  res.start = std::max(gt.first_pts, pred.first_pts);
  res.end = std::min(gt.end_aligned, pred.end_aligned);
  if (res.end <= res.start)
    throw EvalError(fmt::format(
        "{} and {}: no temporal overlap (ground truth covers [{:.3f}, {:.3f}] s, prediction "
        "[{:.3f}, {:.3f}] s on the video pts axis)",
        gt.path, pred.path, gt.first_pts / 1e9, gt.end_aligned / 1e9, pred.first_pts / 1e9, pred.end_aligned / 1e9));
  const int64_t bin_ns = static_cast<int64_t>(opt.bin_ms) * 1'000'000;
  const size_t n = static_cast<size_t>((res.end - res.start + bin_ns - 1) / bin_ns);
  auto g = bin_track(gt, res.start, res.end, bin_ns, n);
  auto p = bin_track(pred, res.start, res.end, bin_ns, n);
  auto& s = res.samples;
  s.bins = n;
  for (size_t i = 0; i < n; ++i) {
    if (g.moved[i] || p.moved[i]) {
      s.px_gt.push_back(static_cast<double>(g.sx[i])), s.px_pred.push_back(static_cast<double>(p.sx[i]));
      s.py_gt.push_back(static_cast<double>(g.sy[i])), s.py_pred.push_back(static_cast<double>(p.sy[i]));
    }
    s.ax_gt.push_back(static_cast<double>(g.sx[i])), s.ax_pred.push_back(static_cast<double>(p.sx[i]));
    s.ay_gt.push_back(static_cast<double>(g.sy[i])), s.ay_pred.push_back(static_cast<double>(p.sy[i]));
    s.abs_gt_x += std::abs(static_cast<double>(g.sx[i])), s.abs_gt_y += std::abs(static_cast<double>(g.sy[i]));
    s.abs_pred_x += std::abs(static_cast<double>(p.sx[i])), s.abs_pred_y += std::abs(static_cast<double>(p.sy[i]));
    score_labels(g.keys[i], p.keys[i], opt.empty_bins_as_correct, s.key_hits, s.key_count);
    score_labels(g.buttons[i], p.buttons[i], opt.empty_bins_as_correct, s.button_hits, s.button_count);
    if (g.wheeled[i] || p.wheeled[i]) {
      ++s.scroll_count;
      if (g.wheel_v[i] == p.wheel_v[i] && g.wheel_h[i] == p.wheel_h[i]) ++s.scroll_hits;
    }
    const bool ga = g.moved[i] || !g.keys[i].empty() || !g.buttons[i].empty() || g.wheeled[i];
    const bool pa = p.moved[i] || !p.keys[i].empty() || !p.buttons[i].empty() || p.wheeled[i];
    if (ga) ++s.gt_acted, s.gt_acted_pred_acted += pa;
    else ++s.gt_idle, s.gt_idle_pred_acted += pa;
  }
  res.metrics = metrics_from(s, opt);
  res.metrics.duration_sec = static_cast<double>(res.end - res.start) / 1e9;
  return res;
}

namespace {

struct ActionCounts {
  uint64_t moves = 0, presses = 0, buttons = 0, wheels = 0;
};

ActionCounts count_actions(const EvalTrack& t, int64_t start, int64_t end) {
  ActionCounts c;
  for (const auto& e : t.events) {
    if (e.t < start || e.t >= end) continue;
    if (e.kind == 1) c.presses += e.press;
    if (e.kind != 2) continue;
    if (e.wheel_v || e.wheel_h) ++c.wheels;
    else if (e.button_flags) ++c.buttons;
    else if (e.dx || e.dy) ++c.moves;
  }
  return c;
}

std::string share(const std::optional<double>& v) { return v ? fmt::format("{:.0f} %", 100 * *v) : "n/a"; }

}  // namespace

std::string summary_text(const EvalTrack& gt, const EvalTrack& pred, const PairResult& r) {
  const auto& m = r.metrics;
  const auto g = count_actions(gt, r.start, r.end), p = count_actions(pred, r.start, r.end);
  std::string s;
  s += fmt::format("{:.1f} s scored ({} bins of {:g} ms) of {} against {}\n", m.duration_sec, m.num_bins, m.bin_size_ms,
                   pred.path, gt.path);
  s += fmt::format("  the player:     {} mouse moves, {} key presses, {} button and {} wheel events\n", g.moves,
                   g.presses, g.buttons, g.wheels);
  s += fmt::format("  the prediction: {} mouse moves, {} key presses, {} button and {} wheel events\n", p.moves,
                   p.presses, p.buttons, p.wheels);
  // mouse
  if (m.pearson_x && m.pearson_y) {
    s += fmt::format(
        "  mouse:    Pearson X {:.3f}, Y {:.3f} over the {} bins where either side moved (1 = the same "
        "movement, 0 = unrelated)\n",
        *m.pearson_x, *m.pearson_y, m.move_samples);
  } else {
    std::string why;
    if (g.moves == 0 && p.moves == 0) why = "neither side moved the mouse";
    else if (p.moves == 0) why = "no predicted mouse movement";
    else if (g.moves == 0) why = "the player did not move the mouse";
    else why = fmt::format("only {} bins with movement, or one side constant in X or Y", m.move_samples);
    s += fmt::format("  mouse:    {}: Pearson {}\n", why,
                     m.pearson_x   ? fmt::format("X {:.3f}, Y undefined", *m.pearson_x)
                     : m.pearson_y ? fmt::format("X undefined, Y {:.3f}", *m.pearson_y)
                                   : std::string("undefined"));
  }
  // keys and buttons
  if (m.key_accuracy)
    s += fmt::format("  keys:     accuracy {:.3f} over {} (key, bin) pairs with a key event on either side\n",
                     *m.key_accuracy, m.key_samples);
  else s += "  keys:     no key events on either side: accuracy undefined\n";
  if (m.button_accuracy)
    s += fmt::format("  buttons:  accuracy {:.3f} over {} (button, bin) pairs\n", *m.button_accuracy, m.button_samples);
  else s += "  buttons:  no button events on either side: accuracy undefined\n";
  s += fmt::format(
      "  acting:   the prediction acts in {} of the {} bins where the player acted, and in {} of the {} "
      "where the player did not\n",
      share(m.acts_when_player_acted), m.player_acted_bins, share(m.acts_when_player_idle), m.player_idle_bins);
  return s;
}

PairResult evaluate_files(const std::string& gt, const std::string& pred, const EvalOptions& opt) {
  return evaluate_pair(load_track(gt), load_track(pred), opt);
}

// ---------------------------------------------------------------------------------------------
// JSON

std::string py_float(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  if (v == 0) return std::signbit(v) ? "-0.0" : "0.0";
  char buf[64];
  auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::scientific);
  std::string sci(buf, r.ptr);  // shortest round-trip digits: "-d.ddde+XX"
  bool neg = sci[0] == '-';
  if (neg) sci.erase(0, 1);
  auto epos = sci.find('e');
  int exp = std::stoi(sci.substr(epos + 1));
  std::string digits;
  for (char c : sci.substr(0, epos))
    if (c != '.') digits += c;
  std::string out;
  if (exp >= -4 && exp < 16) {
    if (exp < 0) {
      out = "0." + std::string(static_cast<size_t>(-exp - 1), '0') + digits;
    } else if (static_cast<size_t>(exp) + 1 >= digits.size()) {
      out = digits + std::string(static_cast<size_t>(exp) + 1 - digits.size(), '0') + ".0";
    } else {
      out = digits.substr(0, static_cast<size_t>(exp) + 1) + "." + digits.substr(static_cast<size_t>(exp) + 1);
    }
  } else {
    out = digits.substr(0, 1);
    if (digits.size() > 1) out += "." + digits.substr(1);
    out += fmt::format("e{}{:02d}", exp < 0 ? '-' : '+', std::abs(exp));
  }
  return neg ? "-" + out : out;
}

namespace {

std::string opt_float(const std::optional<double>& v) { return v ? py_float(*v) : "null"; }

// A tiny ordered JSON builder that prints like Python's json.dumps(indent=N).
struct Obj {
  std::vector<std::pair<std::string, std::string>> items;  // key, already-rendered value (may be multi-line)
  Obj& add(const std::string& k, std::string v) {
    items.emplace_back(k, std::move(v));
    return *this;
  }
};

std::string quote(const std::string& s) {
  std::string o = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') o += '\\', o += static_cast<char>(c);
    else if (c == '\n') o += "\\n";
    else if (c == '\t') o += "\\t";
    else if (c < 0x20) o += fmt::format("\\u{:04x}", c);
    else o += static_cast<char>(c);
  }
  return o + "\"";
}

std::string render(const Obj& o, int indent, int level) {
  if (o.items.empty()) return "{}";
  const std::string pad(static_cast<size_t>(indent * (level + 1)), ' '),
      end_pad(static_cast<size_t>(indent * level), ' ');
  std::string s = "{\n";
  for (size_t i = 0; i < o.items.size(); ++i) {
    s += pad + quote(o.items[i].first) + ": " + o.items[i].second;
    s += i + 1 < o.items.size() ? ",\n" : "\n";
  }
  return s + end_pad + "}";
}

std::string render_list(const std::vector<std::string>& v, int indent, int level) {
  if (v.empty()) return "[]";
  const std::string pad(static_cast<size_t>(indent * (level + 1)), ' '),
      end_pad(static_cast<size_t>(indent * level), ' ');
  std::string s = "[\n";
  for (size_t i = 0; i < v.size(); ++i) s += pad + v[i] + (i + 1 < v.size() ? ",\n" : "\n");
  return s + end_pad + "]";
}

std::string config_json(const EvalOptions& opt, int indent, int level) {
  Obj c;
  c.add("bin_size_ms", py_float(opt.bin_ms)).add("empty_bins_as_correct", opt.empty_bins_as_correct ? "true" : "false");
  return render(c, indent, level);
}

}  // namespace

std::string metrics_json(const EvalMetrics& m, bool reference_only, int indent, int level) {
  const int l1 = level + 1;
  Obj root, config, summary, move, button, key;
  config.add("bin_size_ms", py_float(m.bin_size_ms))
      .add("empty_bins_as_correct", m.empty_bins_as_correct ? "true" : "false");
  summary.add("duration_sec", py_float(m.duration_sec)).add("num_bins", std::to_string(m.num_bins));
  move.add("pearson_x", opt_float(m.pearson_x))
      .add("pearson_y", opt_float(m.pearson_y))
      .add("scale_ratio_x", opt_float(m.scale_ratio_x))
      .add("scale_ratio_y", opt_float(m.scale_ratio_y))
      .add("sample_count", std::to_string(m.move_samples));
  button.add("button_accuracy", opt_float(m.button_accuracy)).add("sample_count", std::to_string(m.button_samples));
  key.add("key_accuracy", opt_float(m.key_accuracy)).add("sample_count", std::to_string(m.key_samples));
  root.add("config", render(config, indent, l1))
      .add("summary", render(summary, indent, l1))
      .add("mouse_move", render(move, indent, l1))
      .add("mouse_button", render(button, indent, l1))
      .add("keyboard", render(key, indent, l1));
  if (!reference_only) {
    Obj extra;
    extra.add("pearson_all_bins_x", opt_float(m.pearson_all_x))
        .add("pearson_all_bins_y", opt_float(m.pearson_all_y))
        .add("scroll_accuracy", opt_float(m.scroll_accuracy))
        .add("scroll_sample_count", std::to_string(m.scroll_samples))
        .add("acts_when_player_acted", opt_float(m.acts_when_player_acted))
        .add("acts_when_player_idle", opt_float(m.acts_when_player_idle))
        .add("player_acted_bins", std::to_string(m.player_acted_bins))
        .add("player_idle_bins", std::to_string(m.player_idle_bins));
    root.add("extra", render(extra, indent, l1));
  }
  return render(root, indent, level);
}

// ---------------------------------------------------------------------------------------------
// Batches

namespace {

void mean_into(std::optional<double>& out, const std::vector<std::optional<double>>& vals) {
  double sum = 0;
  size_t n = 0;
  for (auto& v : vals)
    if (v) sum += *v, ++n;
  out = n ? std::optional<double>(sum / static_cast<double>(n)) : std::nullopt;
}

}  // namespace

BatchSummary summarize(const std::vector<const EpisodeResult*>& episodes, const EvalOptions& opt) {
  BatchSummary b;
  EvalSamples all;
  double duration = 0;
  std::vector<std::optional<double>> v[11];
  double dur_sum = 0, bins_sum = 0;
  for (auto* e : episodes) {
    if (!e->result) {
      ++b.failed;
      continue;
    }
    ++b.episodes;
    all.append(e->result->samples);
    const auto& m = e->result->metrics;
    duration += m.duration_sec;
    dur_sum += m.duration_sec, bins_sum += static_cast<double>(m.num_bins);
    const std::optional<double> vals[11] = {m.pearson_x,
                                            m.pearson_y,
                                            m.scale_ratio_x,
                                            m.scale_ratio_y,
                                            m.button_accuracy,
                                            m.key_accuracy,
                                            m.pearson_all_x,
                                            m.pearson_all_y,
                                            m.scroll_accuracy,
                                            static_cast<double>(m.move_samples),
                                            static_cast<double>(m.key_samples)};
    for (int i = 0; i < 11; ++i) v[i].push_back(vals[i]);
  }
  b.pooled = metrics_from(all, opt);
  b.pooled.duration_sec = duration;
  b.mean = b.pooled;  // counts stay the pooled totals
  mean_into(b.mean.pearson_x, v[0]);
  mean_into(b.mean.pearson_y, v[1]);
  mean_into(b.mean.scale_ratio_x, v[2]);
  mean_into(b.mean.scale_ratio_y, v[3]);
  mean_into(b.mean.button_accuracy, v[4]);
  mean_into(b.mean.key_accuracy, v[5]);
  mean_into(b.mean.pearson_all_x, v[6]);
  mean_into(b.mean.pearson_all_y, v[7]);
  mean_into(b.mean.scroll_accuracy, v[8]);
  if (b.episodes) {
    b.mean.duration_sec = dur_sum / static_cast<double>(b.episodes);
    b.mean.num_bins = static_cast<uint64_t>(std::llround(bins_sum / static_cast<double>(b.episodes)));
  }
  return b;
}

namespace {

std::vector<std::string> game_names(const std::vector<EpisodeResult>& eps) {
  std::vector<std::string> games;
  for (auto& e : eps)
    if (std::find(games.begin(), games.end(), e.game) == games.end()) games.push_back(e.game);
  std::sort(games.begin(), games.end());
  return games;
}

std::vector<const EpisodeResult*> of_game(const std::vector<EpisodeResult>& eps, const std::string* game) {
  std::vector<const EpisodeResult*> out;
  for (auto& e : eps)
    if (!game || e.game == *game) out.push_back(&e);
  return out;
}

std::string summary_obj(const BatchSummary& s, int indent, int level) {
  Obj o;
  o.add("episodes", std::to_string(s.episodes)).add("failed", std::to_string(s.failed));
  o.add("pooled", metrics_json(s.pooled, false, indent, level + 1));
  o.add("mean_of_episodes", metrics_json(s.mean, false, indent, level + 1));
  return render(o, indent, level);
}

}  // namespace

std::string batch_json(const std::vector<EpisodeResult>& eps, const EvalOptions& opt) {
  const int ind = 2;
  Obj root;
  root.add("config", config_json(opt, ind, 1));
  std::vector<std::string> list;
  for (auto& e : eps) {
    Obj o;
    o.add("name", quote(e.name)).add("game", quote(e.game)).add("gt", quote(e.gt)).add("pred", quote(e.pred));
    if (e.result) o.add("metrics", metrics_json(e.result->metrics, false, ind, 3));
    else o.add("error", quote(e.error));
    list.push_back(render(o, ind, 2));
  }
  root.add("episodes", render_list(list, ind, 1));
  auto all = summarize(of_game(eps, nullptr), opt);
  root.add("all", summary_obj(all, ind, 1));
  Obj games;
  for (auto& g : game_names(eps)) games.add(g, summary_obj(summarize(of_game(eps, &g), opt), ind, 2));
  root.add("games", render(games, ind, 1));
  return render(root, ind, 0) + "\n";
}

std::string games_table(const std::vector<EpisodeResult>& eps, const EvalOptions& opt, bool csv) {
  auto cell = [](const std::optional<double>& v, int prec) {
    return v ? (std::isinf(*v) ? std::string("inf") : fmt::format("{:.{}f}", *v, prec)) : std::string("-");
  };
  std::string out;
  const char* header[] = {"game",         "aggregate",       "episodes",        "failed",
                          "pearson_x",    "pearson_y",       "scale_ratio_x",   "scale_ratio_y",
                          "key_accuracy", "button_accuracy", "scroll_accuracy", "pearson_all_x",
                          "pearson_all_y"};
  auto row = [&](const std::vector<std::string>& cells) {
    if (csv) {
      for (size_t i = 0; i < cells.size(); ++i) out += (i ? "," : "") + cells[i];
      out += "\n";
    } else {
      out += "|";
      for (auto& c : cells) out += " " + c + " |";
      out += "\n";
    }
  };
  std::vector<std::string> h(std::begin(header), std::end(header));
  row(h);
  if (!csv) row(std::vector<std::string>(h.size(), "---"));
  auto add = [&](const std::string& name, const BatchSummary& s) {
    for (int pooled = 0; pooled < 2; ++pooled) {
      const EvalMetrics& m = pooled ? s.pooled : s.mean;
      row({name, pooled ? "pooled" : "mean_of_episodes", std::to_string(s.episodes), std::to_string(s.failed),
           cell(m.pearson_x, 3), cell(m.pearson_y, 3), cell(m.scale_ratio_x, 2), cell(m.scale_ratio_y, 2),
           cell(m.key_accuracy, 3), cell(m.button_accuracy, 3), cell(m.scroll_accuracy, 3), cell(m.pearson_all_x, 3),
           cell(m.pearson_all_y, 3)});
    }
  };
  for (auto& g : game_names(eps)) add(g, summarize(of_game(eps, &g), opt));
  add("all", summarize(of_game(eps, nullptr), opt));
  return out;
}

}  // namespace d2e::idm
