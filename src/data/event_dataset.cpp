#include "data/event_dataset.hpp"

#include "data/errors.hpp"
#include "mcap/codec.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

namespace fs = std::filesystem;
using nlohmann::json;

namespace d2e::data {

namespace {

json config_json(const EventDatasetConfig& c) {
  const auto& s = c.stage1;
  json given = json::array();
  for (auto [a, b] : s.given) given.push_back({a, b});
  return {{"topics", s.topics},
          {"mouse_from_absolute", s.mouse_from_absolute},
          {"intervals", s.intervals == IntervalMode::All     ? "all"
                        : s.intervals == IntervalMode::Given ? "given"
                                                             : "inactivity"},
          {"screen_gap_s", s.screen_gap_s},
          {"input_gap_s", s.input_gap_s},
          {"given_intervals_s", given},
          {"rate_hz", {{"screen", s.screen_hz}, {"mouse/raw", s.mouse_hz}, {"keyboard", 0}}},
          {"on_bad", s.on_bad == BadEventPolicy::Error ? "error" : "skip"},
          {"check_media", s.check_media},
          {"test_fraction", c.test_fraction},
          {"seed", c.seed},
          {"given_splits", c.given_splits.size()}};
}

json kinds_json(const std::array<uint64_t, kEventKinds>& a) {
  return {{"keyboard", a[0]}, {"mouse/raw", a[1]}, {"screen", a[2]}};
}
json bad_json(const std::array<uint64_t, kBadInputKinds>& a) {
  return {{"unsupported", a[0]}, {"out_of_range", a[1]}, {"missing_media", a[2]}};
}

void add_stats(Stage1Stats& t, const Stage1Stats& s) {
  for (auto& [k, v] : s.messages) t.messages[k] += v;
  for (auto& [k, v] : s.ignored_topics) t.ignored_topics[k] += v;
  for (int i = 0; i < kEventKinds; ++i) t.events[i] += s.events[i];
  for (int i = 0; i < kBadInputKinds; ++i) t.bad[i] += s.bad[i];
  t.kept_ns += s.kept_ns;
}

void add_stats_json(Stage1Stats& t, const json& j) {
  for (auto& [k, v] : j.at("messages").items()) t.messages[k] += v.get<uint64_t>();
  for (auto& [k, v] : j.at("ignored_topics").items()) t.ignored_topics[k] += v.get<uint64_t>();
  const char* kinds[] = {"keyboard", "mouse/raw", "screen"};
  for (int i = 0; i < kEventKinds; ++i) t.events[i] += j.at("events").at(kinds[i]).get<uint64_t>();
  const char* bads[] = {"unsupported", "out_of_range", "missing_media"};
  for (int i = 0; i < kBadInputKinds; ++i) t.bad[i] += j.at("bad").at(bads[i]).get<uint64_t>();
  t.kept_ns += j.at("kept_ns").get<int64_t>();
}

struct Converted {
  std::optional<Stage1Result> result;
  std::string error;
};

void write_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  if (!out.flush()) throw Error(path + ": cannot write");
}

json read_meta(const std::string& dir) {
  std::ifstream in(dir + "/meta.json");
  if (!in) throw Error(dir + ": not an event dataset (no meta.json; an incomplete build has none)");
  json j;
  try {
    in >> j;
  } catch (const std::exception& e) {
    throw Error(fmt::format("{}/meta.json: invalid JSON ({})", dir, e.what()));
  }
  if (j.value("format", "") != kEventFormat)
    throw Error(fmt::format("{}/meta.json: format is '{}', expected {}", dir, j.value("format", ""), kEventFormat));
  return j;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Writes the dataset's files from finished parts; meta.json last.
void write_dataset(const std::string& out_dir, const std::string& episodes_text, const std::string& train_text,
                   const std::string& test_text, json meta) {
  fs::create_directories(out_dir + "/train");
  fs::create_directories(out_dir + "/test");
  fs::remove(out_dir + "/meta.json");
  write_file(out_dir + "/episodes.jsonl", episodes_text);
  write_file(out_dir + "/train/events.jsonl", train_text);
  write_file(out_dir + "/test/events.jsonl", test_text);
  write_file(out_dir + "/meta.json", meta.dump(2) + "\n");
}

}  // namespace

std::vector<Recording> find_recordings(const std::vector<std::string>& inputs, std::string& root,
                                       std::vector<std::string>* skipped, bool follow_symlinks) {
  std::set<std::string> files;
  auto skip = [&](const fs::path& p, const std::string& why) {
    if (skipped) skipped->push_back(mcap::printable(p.string()) + ": " + why);
  };
  auto add_file = [&](const fs::path& p) {
    std::string f = fs::weakly_canonical(p).generic_string();
    if (!mcap::is_valid_utf8(f))
      throw InvalidInputError(mcap::printable(p.string()) +
                              ": file name is not valid UTF-8 (episode paths are stored as JSON text); rename it");
    files.insert(std::move(f));
  };
  for (const auto& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      std::set<std::string> visited;  // canonical directories searched (follow_symlinks: loop detection)
      visited.insert(fs::weakly_canonical(in, ec).generic_string());
      auto opts = follow_symlinks ? fs::directory_options::follow_directory_symlink : fs::directory_options::none;
      for (auto it = fs::recursive_directory_iterator(in, opts, ec); !ec && it != fs::recursive_directory_iterator();
           it.increment(ec)) {
        std::error_code e2;
        const fs::path& p = it->path();
        const bool link = it->is_symlink(e2);
        if (it->is_directory(e2)) {  // a directory, or a link to one
          if (link && !follow_symlinks) {
            skip(p, "symbolic link to a directory, not followed (--follow-symlinks follows them)");
            continue;
          }
          std::string canon = fs::weakly_canonical(p, e2).generic_string();
          if (!visited.insert(canon).second) {
            it.disable_recursion_pending();
            skip(p, "directory already searched (a symbolic link loop or a second link to it), not searched again");
          }
          continue;
        }
        if (link && !fs::exists(p, e2)) {
          if (p.extension() == ".mcap") skip(p, "broken symbolic link");
          continue;
        }
        if (it->is_regular_file(e2) && p.extension() == ".mcap") add_file(p);
      }
      if (ec) throw Error(fmt::format("{}: cannot list ({})", mcap::printable(in), ec.message()));
    } else if (fs::is_regular_file(in, ec)) {
      add_file(in);
    } else {
      throw Error(mcap::printable(in) + ": no such file or directory");
    }
  }
  if (files.empty()) throw Error("no .mcap recordings found in the inputs");
  // deepest common folder
  fs::path common = fs::path(*files.begin()).parent_path();
  for (const auto& f : files) {
    fs::path d = fs::path(f).parent_path(), c;
    for (auto i = common.begin(), j = d.begin(); i != common.end() && j != d.end() && *i == *j; ++i, ++j) c /= *i;
    common = c;
  }
  root = common.generic_string();
  std::vector<Recording> out;
  for (const auto& f : files) out.push_back({f, fs::path(f).lexically_relative(common).generic_string()});
  std::sort(out.begin(), out.end(), [](const Recording& a, const Recording& b) { return a.episode < b.episode; });
  return out;
}

bool is_test_episode(const std::string& episode_path, uint64_t seed, double test_fraction) {
  if (test_fraction <= 0) return false;
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : episode_path) h = (h ^ c) * 1099511628211ull;
  uint64_t z = h + seed * 0x9E3779B97F4A7C15ull + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53 < test_fraction;
}

EventDatasetSummary build_event_dataset(const std::vector<std::string>& inputs, const std::string& out_dir,
                                        const EventDatasetConfig& config, d2e::Progress* progress,
                                        const std::function<void(const std::string&)>& on_episode) {
  if (config.shard_count == 0 || config.shard_index >= config.shard_count)
    throw Error(fmt::format("shard {}/{}: the index must be below the count", config.shard_index, config.shard_count));
  std::string root;
  EventDatasetSummary sum;
  auto all = find_recordings(inputs, root, &sum.skipped, config.follow_symlinks);
  std::vector<Recording> recs;
  for (size_t i = 0; i < all.size(); ++i)
    if (i % config.shard_count == config.shard_index) recs.push_back(all[i]);
  if (progress) progress->set_total(recs.size());

  // The output first: a place that cannot be written is found before any work is done.
  {
    std::error_code ec;
    if (fs::exists(out_dir, ec) && !fs::is_directory(out_dir, ec))
      throw Error(mcap::printable(out_dir) + ": exists and is not a directory (the output must be a directory)");
    for (const char* sub : {"/train", "/test"}) {
      fs::create_directories(out_dir + sub, ec);
      if (ec)
        throw Error(
            fmt::format("{}: cannot create the output directory ({})", mcap::printable(out_dir + sub), ec.message()));
    }
    fs::remove(out_dir + "/meta.json", ec);
    if (ec) throw Error(fmt::format("{}: cannot remove ({})", mcap::printable(out_dir + "/meta.json"), ec.message()));
  }
  std::ofstream ep_out(out_dir + "/episodes.jsonl", std::ios::binary | std::ios::trunc),
      train_out(out_dir + "/train/events.jsonl", std::ios::binary | std::ios::trunc),
      test_out(out_dir + "/test/events.jsonl", std::ios::binary | std::ios::trunc);
  for (auto [f, name] :
       {std::pair{&ep_out, "/episodes.jsonl"}, {&train_out, "/train/events.jsonl"}, {&test_out, "/test/events.jsonl"}})
    if (!*f) throw Error(fmt::format("{}: cannot create ({})", mcap::printable(out_dir + name), std::strerror(errno)));

  std::vector<Converted> results(recs.size());
  std::vector<char> done(recs.size(), 0);
  std::mutex mu;
  std::condition_variable cv;
  size_t next = 0;
  bool stop = false;
  size_t written = 0;  // guarded by mu: results are held for at most `window` files ahead of the writer
  const size_t window = 2 * std::max(1u, config.threads) + 2;
  auto worker = [&] {
    for (;;) {
      size_t i;
      {
        std::unique_lock lk(mu);
        cv.wait(lk, [&] { return stop || next >= recs.size() || next < written + window; });
        if (stop || next >= recs.size()) return;
        i = next++;
      }
      Converted c;
      try {
        c.result = convert_recording(recs[i].path, recs[i].episode, config.stage1);
      } catch (const std::exception& e) {
        c.error = e.what();
      } catch (...) {
        c.error = recs[i].path + ": unknown error while converting";
      }
      std::lock_guard lk(mu);
      results[i] = std::move(c);
      done[i] = 1;
      cv.notify_all();
    }
  };
  // Stops and joins the workers however this function is left (an exception while writing
  // must not meet joinable threads: that would be std::terminate).
  std::vector<std::thread> pool;
  struct Joiner {
    std::mutex& mu;
    std::condition_variable& cv;
    bool& stop;
    std::vector<std::thread>& pool;
    ~Joiner() {
      {
        std::lock_guard lk(mu);
        stop = true;
      }
      cv.notify_all();
      for (auto& t : pool)
        if (t.joinable()) t.join();
    }
  } joiner{mu, cv, stop, pool};
  unsigned nthreads = std::max(1u, std::min<unsigned>(config.threads, static_cast<unsigned>(recs.size())));
  for (unsigned t = 0; t < nthreads; ++t) pool.emplace_back(worker);

  std::string first_error;
  for (size_t i = 0; i < recs.size(); ++i) {
    Converted c;
    {
      std::unique_lock lk(mu);
      cv.wait(lk, [&] { return done[i] != 0; });
      c = std::move(results[i]);
      written = i + 1;
    }
    cv.notify_all();
    bool test = is_test_episode(recs[i].episode, config.seed, config.test_fraction);
    if (auto g = config.given_splits.find(fs::weakly_canonical(fs::absolute(recs[i].path)).generic_string());
        g != config.given_splits.end())
      test = g->second == "test";
    json line = {{"path", recs[i].episode}, {"split", test ? "test" : "train"}};
    if (!c.result) {
      if (config.stage1.on_bad == BadEventPolicy::Error) {
        first_error = c.error;
        break;
      }
      line["error"] = c.error;
      c.result = Stage1Result{};
      sum.failed++;
    }
    const Stage1Stats& s = c.result->stats;
    json ivs = json::array();
    for (auto [a, b] : s.intervals) ivs.push_back({a, b});
    line["intervals"] = ivs;
    line["kept_ns"] = s.kept_ns;
    line["messages"] = s.messages;
    line["ignored_topics"] = s.ignored_topics;
    line["events"] = kinds_json(s.events);
    line["bad"] = bad_json(s.bad);
    line["bad_examples"] = s.bad_examples;
    // Strings from the recording (examples of bad input) may hold invalid UTF-8: replaced
    // (paths and topics are valid: checked when found and when read).
    std::string l = line.dump(-1, ' ', false, json::error_handler_t::replace);
    ep_out << l << "\n";
    write_episode_jsonl(c.result->episode, test ? test_out : train_out);
    (test ? sum.test : sum.train)++;
    sum.episodes++;
    add_stats(sum.total, s);
    if (on_episode) on_episode(l);
    if (progress) progress->advance();
  }
  if (!first_error.empty()) throw InvalidInputError(first_error);
  if (!ep_out.flush() || !train_out.flush() || !test_out.flush())
    throw Error(out_dir + ": cannot write the dataset files");

  json meta = {
      {"format", kEventFormat},
      {"stage", "event"},
      {"mcap_root_directory", root},
      {"num_episodes", sum.episodes},
      {"splits", {{"train", sum.train}, {"test", sum.test}}},
      {"config", config_json(config)},
      {"shard", config.shard_count > 1 ? json{{"index", config.shard_index}, {"count", config.shard_count}} : json()}};
  write_file(out_dir + "/meta.json", meta.dump(2) + "\n");
  return sum;
}

EventDatasetSummary merge_event_datasets(const std::vector<std::string>& dirs, const std::string& out_dir,
                                         bool allow_partial) {
  if (dirs.empty()) throw Error("merge: no shard directories given");
  // The shard set first: complete (0..N-1 of one N, each once) unless allow_partial.
  json partial;
  {
    std::map<unsigned, std::string> have;  // index -> dir
    std::set<unsigned> counts;
    json labels = json::array(), indexes = json::array();
    for (const auto& dir : dirs) {
      json sh = read_meta(dir).value("shard", json());
      unsigned i = sh.is_object() ? sh.at("index").get<unsigned>() : 0;
      unsigned n = sh.is_object() ? sh.at("count").get<unsigned>() : 1;
      counts.insert(n);
      labels.push_back(fmt::format("{}/{}", i, n));
      indexes.push_back(i);
      auto [it, fresh] = have.emplace(i, dir);
      if (!fresh && counts.size() == 1)
        throw Error(
            fmt::format("{}: is shard {} of {} like {} (a shard may be given once: its episodes would be in "
                        "more than one shard)",
                        dir, i, n, it->second));
    }
    std::string problem;
    if (counts.size() > 1) {
      problem = "the directories are shards of different sets (";
      for (size_t k = 0; k < dirs.size(); ++k)
        problem += fmt::format("{}{} is shard {}", k ? ", " : "", dirs[k], labels[k].get<std::string>());
      problem += "); merge the shards of one `owl data events --shard I/N` run";
    } else {
      unsigned n = *counts.begin();
      for (unsigned i = 0; i < n; ++i)
        if (!have.count(i)) {
          problem += fmt::format("{}shard {} of {} is missing", problem.empty() ? "" : ", ", i, n);
        }
      if (!problem.empty()) problem = "incomplete shard set: " + problem;
    }
    if (!problem.empty()) {
      if (!allow_partial)
        throw Error("merge: " + problem + " (--allow-partial merges them anyway, recorded in meta.json)");
      partial = counts.size() > 1 ? json{{"shard_count", nullptr}, {"shards", labels}}
                                  : json{{"shard_count", *counts.begin()}, {"shards", indexes}};
    }
  }
  json meta0;
  std::vector<std::pair<std::string, std::string>> episode_lines;  // path, line
  std::vector<Episode> train, test;
  std::set<std::string> paths;
  for (size_t d = 0; d < dirs.size(); ++d) {
    json meta = read_meta(dirs[d]);
    if (d == 0) {
      meta0 = meta;
    } else {
      if (meta.at("config") != meta0.at("config"))
        throw Error(fmt::format("{}: built with another configuration than {}", dirs[d], dirs[0]));
      if (meta.at("mcap_root_directory") != meta0.at("mcap_root_directory"))
        throw Error(fmt::format("{}: mcap_root_directory {} differs from {}'s {}", dirs[d],
                                meta.at("mcap_root_directory").dump(), dirs[0],
                                meta0.at("mcap_root_directory").dump()));
    }
    std::istringstream in(read_text(dirs[d] + "/episodes.jsonl"));
    std::string l;
    for (size_t n = 1; std::getline(in, l); ++n) {
      if (l.empty()) continue;
      json j;
      try {
        j = json::parse(l);
      } catch (const std::exception& e) {
        throw Error(fmt::format("{}/episodes.jsonl:{}: invalid JSON ({})", dirs[d], n, e.what()));
      }
      std::string p = j.at("path").get<std::string>();
      if (!paths.insert(p).second) throw Error(fmt::format("{}: episode {} is in more than one shard", dirs[d], p));
      episode_lines.push_back({p, l});
    }
    for (auto* split : {"train", "test"}) {
      auto eps = read_events_jsonl(event_dataset_split_file(dirs[d], split));
      auto& dst = std::string(split) == "train" ? train : test;
      for (auto& e : eps) dst.push_back(std::move(e));
    }
  }
  std::sort(episode_lines.begin(), episode_lines.end());
  auto by_path = [](const Episode& a, const Episode& b) { return a.path < b.path; };
  std::sort(train.begin(), train.end(), by_path);
  std::sort(test.begin(), test.end(), by_path);
  EventDatasetSummary sum;
  std::string episodes_text;
  for (auto& [p, l] : episode_lines) {
    episodes_text += l + "\n";
    json j = json::parse(l);
    (j.at("split") == "test" ? sum.test : sum.train)++;
    if (j.contains("error")) sum.failed++;
    add_stats_json(sum.total, j);
    sum.episodes++;
  }
  std::ostringstream tr, te;
  write_events_jsonl(train, tr);
  write_events_jsonl(test, te);
  json meta = meta0;
  meta["num_episodes"] = sum.episodes;
  meta["splits"] = {{"train", sum.train}, {"test", sum.test}};
  meta["shard"] = nullptr;
  if (!partial.is_null()) meta["partial"] = partial;
  write_dataset(out_dir, episodes_text, tr.str(), te.str(), meta);
  return sum;
}

bool is_event_dataset(const std::string& dir) {
  std::ifstream in(dir + "/meta.json");
  if (!in) return false;
  try {
    json j;
    in >> j;
    return j.value("format", "") == kEventFormat;
  } catch (...) {
    return false;
  }
}

std::string event_dataset_split_file(const std::string& dir, const std::string& split) {
  if (split != "train" && split != "test") throw Error("split must be train or test, not '" + split + "'");
  return dir + "/" + split + "/events.jsonl";
}

std::string event_dataset_media_root(const std::string& dir) { return read_meta(dir).value("mcap_root_directory", ""); }

}  // namespace d2e::data
