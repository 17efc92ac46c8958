#include "corpus/corpus.hpp"

#include "util/error.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>

namespace fs = std::filesystem;
using nlohmann::json;

namespace d2e::corpus {

namespace {

uint64_t fnv(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}
uint64_t mix(uint64_t s) {
  s += 0x9E3779B97F4A7C15ull;
  s = (s ^ (s >> 30)) * 0xBF58476D1CE4E5B9ull;
  s = (s ^ (s >> 27)) * 0x94D049BB133111EBull;
  return s ^ (s >> 31);
}

json read_json(const fs::path& p) {
  std::ifstream in(p);
  if (!in) throw d2e::Error("cannot read", p.string());
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw d2e::Error(std::string("not valid JSON: ") + e.what(), p.string());
  }
}

void write_json_atomic(const fs::path& p, const json& j) {
  const fs::path tmp = fs::path(p).concat(".tmp");
  {
    std::ofstream out(tmp);
    out << j.dump(1) << "\n";
    if (!out) throw d2e::Error("write failed", tmp.string());
  }
  fs::rename(tmp, p);
}

}  // namespace

Preset preset(const std::string& name) {
  if (name == "default") return {"default", 10, 60, {}};
  if (name == "quick") return {"quick", 1, 12, {}};
  throw std::invalid_argument("unknown preset '" + name + "' (have: default, quick)");
}

uint64_t episode_seed(uint64_t seed, const std::string& game, int index) {
  return mix(mix(seed) ^ fnv(game) ^ mix(static_cast<uint64_t>(index) + 1)) % 1000000000000ull;
}

std::string split_of(const std::string& episode_id, uint64_t seed, double test_fraction) {
  const double u = static_cast<double>(mix(fnv(episode_id) ^ mix(seed ^ 0x5eed)) >> 11) * 0x1.0p-53;
  return u < test_fraction ? "test" : "train";
}

int test_episodes(int episodes, double test_fraction) {
  if (episodes <= 0 || test_fraction <= 0) return 0;
  if (test_fraction >= 1) return episodes;
  const int k = static_cast<int>(std::lround(episodes * test_fraction));
  if (episodes == 1) return k;            // a lone episode is held out only from a fraction of 0.5 up
  return std::clamp(k, 1, episodes - 1);  // a game with 2+ episodes keeps one of each
}

std::string split_of(const std::string& game, int index, int episodes, uint64_t seed, double test_fraction) {
  // the episode's rank among its game's episodes by a seeded hash of their ids: the first k are held out
  auto key = [&](int i) { return mix(fnv(fmt::format("{}-{:03}", game, i)) ^ mix(seed ^ 0x5eed)); };
  const uint64_t mine = key(index);
  int rank = 0;
  for (int i = 0; i < episodes; ++i)
    if (i != index && (key(i) < mine || (key(i) == mine && i < index))) ++rank;
  return rank < test_episodes(episodes, test_fraction) ? "test" : "train";
}

std::pair<int, int> parse_shard(const std::string& text) {
  auto parse = [](const std::string& what, const std::string& i, const std::string& n) -> std::pair<int, int> {
    try {
      size_t a = 0, b = 0;
      const int ii = std::stoi(i, &a), nn = std::stoi(n, &b);
      if (a != i.size() || b != n.size() || nn < 1 || ii < 0 || ii >= nn) throw std::invalid_argument("range");
      return {ii, nn};
    } catch (const std::exception&) {
      throw std::invalid_argument(fmt::format("{}: expected I/N with 0 <= I < N, got {}/{}", what, i, n));
    }
  };
  if (!text.empty()) {
    const size_t s = text.find('/');
    if (s == std::string::npos) throw std::invalid_argument("--shard '" + text + "': expected I/N");
    return parse("--shard", text.substr(0, s), text.substr(s + 1));
  }
  auto env = [](const char* k) {
    const char* v = std::getenv(k);
    return std::string(v ? v : "");
  };
  if (!env("SLURM_ARRAY_TASK_ID").empty() && !env("SLURM_ARRAY_TASK_COUNT").empty()) {
    int id = std::atoi(env("SLURM_ARRAY_TASK_ID").c_str());
    if (!env("SLURM_ARRAY_TASK_MIN").empty()) id -= std::atoi(env("SLURM_ARRAY_TASK_MIN").c_str());
    return parse("SLURM_ARRAY_TASK_ID/COUNT", std::to_string(id), env("SLURM_ARRAY_TASK_COUNT"));
  }
  if (!env("JOB_COMPLETION_INDEX").empty()) {
    if (env("D2E_SHARD_COUNT").empty())
      throw std::invalid_argument("JOB_COMPLETION_INDEX is set: also set D2E_SHARD_COUNT (the job's completions)");
    return parse("JOB_COMPLETION_INDEX/D2E_SHARD_COUNT", env("JOB_COMPLETION_INDEX"), env("D2E_SHARD_COUNT"));
  }
  return {0, 1};
}

RecordSummary record_corpus(const RecordOptions& o, const std::atomic<bool>& stop,
                            const std::function<void(const std::string&)>& log_fn) {
  if (o.profiles.empty()) throw std::invalid_argument("no profiles to record");
  for (const auto& p : o.profiles) preflight(p);  // every game present before anything starts
  fs::create_directories(o.out);

  struct Job {
    const Profile* profile;
    int index;
    std::string id;
    uint64_t seed;
    int attempt = 0;
  };
  std::deque<Job> queue;
  int global = 0;
  for (int i = 0; i < o.episodes; ++i)
    for (const auto& p : o.profiles) {  // interleave games so parallel episodes mix light and heavy ones
      if (global++ % o.shard_count != o.shard_index) continue;
      queue.push_back({&p, i, fmt::format("{}-{:03}", p.name, i), episode_seed(o.seed, p.name, i)});
    }
  const size_t total = queue.size();

  std::mutex mu;
  std::condition_variable cv;
  const int limit = std::max(1, o.parallel);
  int active = 0;
  size_t finished = 0;
  std::map<std::string, json> entries;  // id -> manifest entry
  RecordSummary sum;
  const auto t0 = std::chrono::steady_clock::now();
  auto log = [&](const std::string& s) {
    if (log_fn) log_fn(s);
  };

  json manifest;
  manifest["d2e_corpus"] = 1;
  manifest["preset"] = o.preset_name;
  manifest["seed"] = o.seed;
  manifest["test_fraction"] = o.test_fraction;
  manifest["seconds"] = o.seconds;
  manifest["max_drop_fraction"] = o.max_drop_fraction;
  manifest["episodes_per_game"] = o.episodes;
  manifest["shard"] = fmt::format("{}/{}", o.shard_index, o.shard_count);
  json profs = json::object();
  for (const auto& p : o.profiles)
    profs[p.name] = {{"hash", p.hash},
                     {"kind", p.kind},
                     {"package", p.package},
                     {"fps", p.fps},
                     {"max_repeated", o.max_repeated >= 0 ? o.max_repeated : p.max_repeated},
                     {"file", fs::path(p.file).filename().string()}};
  manifest["profiles"] = profs;
  auto write_manifest = [&] {  // under mu
    json eps = json::array();
    for (auto& [id, e] : entries) eps.push_back(e);
    manifest["episodes"] = eps;
    manifest["parallel"] = limit;
    write_json_atomic(fs::path(o.out) / "manifest.json", manifest);
  };

  // Per-game parallelism, measured: a game's episode that failed starved (dropped or repeated frames) with c
  // episodes running caps that game at c - 1, and one of its episodes starts only while fewer than its cap run
  // (counting itself), nor does another episode start beside it beyond that cap. Light games keep running at -j.
  std::map<std::string, int> game_limit;
  std::map<std::string, std::string> running;  // episode id -> game
  std::map<std::string, int> peak;             // episode id -> most episodes running at once during it
  auto cap_of = [&](const std::string& game) {
    auto it = game_limit.find(game);
    return it == game_limit.end() ? limit : std::min(limit, it->second);
  };
  auto can_start = [&](const Job& j) {  // under mu
    if (active + 1 > cap_of(j.profile->name)) return false;
    for (const auto& [id, g] : running)
      if (active + 1 > cap_of(g)) return false;
    return true;
  };
  auto next_job = [&]() -> std::deque<Job>::iterator {  // under mu
    for (auto it = queue.begin(); it != queue.end(); ++it)
      if (can_start(*it)) return it;
    return queue.end();
  };

  auto worker = [&] {
    for (;;) {
      Job job;
      int running_with = 0;
      {
        std::unique_lock lk(mu);
        cv.wait(lk, [&] { return stop || queue.empty() || next_job() != queue.end(); });
        if (stop || queue.empty()) return;
        auto it = next_job();
        job = *it;
        queue.erase(it);
        ++active;
        running[job.id] = job.profile->name;
        for (const auto& [id, g] : running) peak[id] = std::max(peak[id], active);
        running_with = active;
        ++job.attempt;
        ++sum.attempts;
      }
      EpisodeSpec spec;
      spec.profile = *job.profile;
      spec.id = job.id;
      spec.seed = job.seed;
      spec.seconds = o.seconds;
      spec.dir = (fs::path(o.out) / job.id).string();
      spec.encoder = o.encoder, spec.preset = o.preset;
      spec.max_repeated = o.max_repeated >= 0 ? o.max_repeated : job.profile->max_repeated;
      spec.max_drop_fraction = o.max_drop_fraction;
      spec.keep_home = o.keep_home;
      log(fmt::format("{}: start (seed {}, attempt {}, {} running)", job.id, job.seed, job.attempt, running_with));
      EpisodeResult r = run_episode(spec, stop, log);
      std::unique_lock lk(mu);
      --active;
      running.erase(job.id);
      running_with = peak[job.id];  // "with c episodes running": the most at once while it recorded
      peak.erase(job.id);
      const auto& s = r.check.stats;
      const bool starved = !r.check.passed("drops") || !r.check.passed("repeated");
      const std::string& game = job.profile->name;
      if (r.status == "failed" && starved && running_with > 1 && cap_of(game) > running_with - 1) {
        game_limit[game] = running_with - 1;
        manifest["parallel_by_game"][game] = running_with - 1;
        log(fmt::format(
            "{}: {} dropped, {:.0f} % repeated frames with {} episodes running: {} now runs with at most {}", job.id,
            s.drops, 100 * s.repeated_fraction, running_with, game, running_with - 1));
      }
      const bool retry = r.status == "failed" && job.attempt <= o.retries && !stop;
      json e = json::parse(episode_json(r, o.out));
      e["split"] = split_of(job.profile->name, job.index, o.episodes, o.seed, o.test_fraction);
      e["attempt"] = job.attempt;
      e["parallel"] = running_with;  // most episodes at once during this one
      if (retry) {
        // Keep the failed attempt for inspection, out of the corpus proper.
        const fs::path dst = fs::path(o.out) / "failed" / fmt::format("{}.attempt{}", job.id, job.attempt);
        std::error_code ec;
        fs::create_directories(dst.parent_path(), ec);
        fs::remove_all(dst, ec);
        fs::rename(spec.dir, dst, ec);
        log(fmt::format("{}: attempt {} failed ({}); recording it again", job.id, job.attempt, r.error.substr(0, 300)));
        json& prev = entries[job.id];
        json attempts = prev.is_object() && prev.contains("failed_attempts") ? prev["failed_attempts"] : json::array();
        attempts.push_back({{"attempt", job.attempt}, {"error", r.error}, {"dir", fs::relative(dst, o.out).string()}});
        prev = json{{"id", job.id}, {"status", "pending"}, {"failed_attempts", attempts}};
        queue.push_front(job);
      } else {
        json& prev = entries[job.id];
        if (prev.is_object() && prev.contains("failed_attempts")) e["failed_attempts"] = prev["failed_attempts"];
        prev = e;
        ++finished;
        if (r.status == "ok") {
          ++sum.ok;
          sum.gameplay_s += s.duration_s;
        } else if (r.status == "interrupted") {
          ++sum.interrupted;
        } else {
          ++sum.failed;
        }
        log(
            fmt::format("[{}/{}] {}: {} | {:.1f} s, {} frames, {} dropped, {:.1f} % repeated, keyboard {} mouse/raw {} "
                        "mouse {} events | wall {:.0f} s{}",
                        finished, total, job.id, r.status, s.duration_s, s.frames, s.drops, 100 * s.repeated_fraction,
                        s.events.count("keyboard") ? s.events.at("keyboard") : 0,
                        s.events.count("mouse/raw") ? s.events.at("mouse/raw") : 0,
                        s.events.count("mouse") ? s.events.at("mouse") : 0, r.wall_s,
                        r.status == "ok" ? "" : " | " + r.error.substr(0, 400)));
      }
      write_manifest();
      cv.notify_all();
    }
  };
  std::vector<std::thread> threads;
  for (int i = 0; i < std::max(1, o.parallel); ++i) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  {
    std::lock_guard lk(mu);
    for (auto& [id, e] : entries)
      if (e.value("status", "") == "pending") e["status"] = "interrupted";
    sum.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    sum.final_parallel = limit;
    for (const auto& [g, n] : game_limit) sum.parallel_by_game[g] = n;
    manifest["wall_s"] = sum.wall_s;
    manifest["gameplay_s"] = sum.gameplay_s;
    write_manifest();
  }
  return sum;
}

int check_corpus(const std::string& dir, bool update, const std::function<void(const std::string&)>& log,
                 bool recheck_failed) {
  const fs::path mpath = fs::path(dir) / "manifest.json";
  json m = read_json(mpath);
  if (!m.contains("d2e_corpus") || !m.contains("episodes"))
    throw d2e::Error("not a d2e corpus manifest (no d2e_corpus/episodes)", mpath.string());
  std::map<std::string, std::string> kinds;
  std::map<std::string, double> fps, max_rep;
  for (auto& [name, p] : m["profiles"].items())
    kinds[name] = p.value("kind", ""), fps[name] = p.value("fps", 20.0), max_rep[name] = p.value("max_repeated", 0.5);
  int bad = 0;
  for (auto& e : m["episodes"]) {
    const std::string id = e.value("id", "?");
    const std::string status = e.value("status", "?");
    const bool recheck = recheck_failed && status == "failed" && e.value("error", "").rfind("check failed:", 0) == 0 &&
                         e.contains("files") && fs::exists(fs::path(dir) / e["files"].value("mcap", ""));
    if (status != "ok" && !recheck) {
      ++bad;
      if (log)
        log(fmt::format("{}: {} (not part of the usable corpus): {}", id, status, e.value("error", "").substr(0, 300)));
      continue;
    }
    const fs::path mcap = fs::path(dir) / e["files"].value("mcap", "");
    CheckSpec cs;
    cs.kind = kinds[e.value("game", "")];
    cs.seconds = e.value("seconds", 0.0);
    cs.fps = fps.count(e.value("game", "")) ? fps[e.value("game", "")] : 20;
    cs.max_repeated = max_rep.count(e.value("game", "")) ? max_rep[e.value("game", "")] : 0.5;
    if (m.contains("max_drop_fraction")) cs.max_drop_fraction = m["max_drop_fraction"].get<double>();
    cs.expect_keys = e.value("key_presses", 0) > 0;
    CheckResult r;
    try {
      r = check_episode(mcap.string(), cs);
    } catch (const std::exception& ex) {
      ++bad;
      if (log) log(fmt::format("{}: FAILED: {}", id, ex.what()));
      if (update) e["status"] = "failed", e["error"] = ex.what();
      continue;
    }
    if (!r.ok()) ++bad;
    if (log)
      log(fmt::format("{}: {}{} | {:.1f} s, {} frames, {} dropped, {:.1f} % repeated{}{}", id, r.ok() ? "ok" : "FAILED",
                      recheck ? " (rechecked; failed when recorded)" : "", r.stats.duration_s, r.stats.frames,
                      r.stats.drops, 100 * r.stats.repeated_fraction,
                      r.stats.repeated_turning_fraction >= 0
                          ? fmt::format(" ({:.1f} % while turning)", 100 * r.stats.repeated_turning_fraction)
                          : "",
                      r.ok() ? "" : " | " + r.failures()));
    if (update) {
      json checks = json::object();
      for (const auto& c : r.items) checks[c.name] = {{"ok", c.ok}, {"value", c.value}, {"detail", c.detail}};
      e["checks"] = checks;
      if (r.stats.repeated_turning_fraction >= 0) e["repeated_turning_fraction"] = r.stats.repeated_turning_fraction;
      if (!r.ok()) {
        e["status"] = "failed", e["error"] = "check failed: " + r.failures();
      } else if (recheck) {
        e["status"] = "ok";
        e["rechecked"] = {{"was", e.value("error", "")}};
        e.erase("error");
      }
    }
  }
  if (update) write_json_atomic(mpath, m);
  return bad;
}

void merge_corpora(const std::vector<std::string>& dirs, const std::string& out) {
  if (dirs.empty()) throw std::invalid_argument("nothing to merge");
  fs::create_directories(out);
  json merged;
  json eps = json::array();
  std::map<std::string, std::string> seen;
  for (const auto& d : dirs) {
    json m = read_json(fs::path(d) / "manifest.json");
    if (!m.contains("d2e_corpus")) throw d2e::Error("not a d2e corpus manifest", d + "/manifest.json");
    if (merged.is_null()) {
      merged = m;
      merged["profiles"] = json::object();
      merged.erase("wall_s");
    }
    for (const char* k : {"seed", "test_fraction"})
      if (m[k] != merged[k])
        throw d2e::Error(fmt::format("{} {} differs from the first shard's {}", k, m[k].dump(), merged[k].dump()), d);
    for (auto& [name, p] : m["profiles"].items()) {
      if (merged["profiles"].contains(name) && merged["profiles"][name]["hash"] != p["hash"])
        throw d2e::Error(fmt::format("profile {} has hash {} but another shard used {}", name, p["hash"].dump(),
                                     merged["profiles"][name]["hash"].dump()),
                         d);
      merged["profiles"][name] = p;
    }
    for (auto e : m["episodes"]) {
      const std::string id = e.value("id", "");
      if (seen.count(id)) throw d2e::Error(fmt::format("episode {} is in both {} and {}", id, seen[id], d));
      seen[id] = d;
      for (auto& [k, v] : e["files"].items()) {
        if (!v.is_string() || v.get<std::string>().empty()) continue;
        v = fs::relative(fs::absolute(fs::path(d) / v.get<std::string>()), fs::absolute(out)).string();
      }
      eps.push_back(e);
    }
  }
  std::sort(eps.begin(), eps.end(), [](const json& a, const json& b) { return a.value("id", "") < b.value("id", ""); });
  merged["episodes"] = eps;
  merged["shard"] = "merged";
  merged["merged_from"] = dirs;
  double gameplay = 0;
  for (auto& e : eps)
    if (e.value("status", "") == "ok") gameplay += e.value("duration_s", 0.0);
  merged["gameplay_s"] = gameplay;
  write_json_atomic(fs::path(out) / "manifest.json", merged);
}

}  // namespace d2e::corpus
