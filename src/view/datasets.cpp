#include "view/datasets.hpp"

#include "data/fsl_dataset.hpp"
#include "idm/eval.hpp"
#include "owa/reader.hpp"
#include "view/errors.hpp"
#include "view/http_util.hpp"

#include <nlohmann/json.hpp>
#include <sys/stat.h>

#include <algorithm>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <unistd.h>

namespace fs = std::filesystem;

namespace d2e::view {

namespace {

std::string dump(const nlohmann::json& j) { return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace); }

std::string dir_kind(const fs::path& d) {
  std::error_code ec;
  if (fs::is_regular_file(d / "metrics.jsonl", ec)) return "run";
  if (fs::is_regular_file(d / "meta.json", ec)) {
    std::ifstream f(d / "meta.json");
    auto j = nlohmann::json::parse(f, nullptr, false);
    if (j.is_object() && j.value("format", "") == data::kFslFormat) return "fsl";
    if (j.is_object()) return "events";
  }
  return "dir";
}

}  // namespace

std::string list_json(const Root& root, const fs::path& dir) {
  if (!fs::is_directory(dir)) throw HttpError(400, "not a folder: " + root.relative(dir));
  nlohmann::json out;
  out["path"] = root.relative(dir);
  out["kind"] = dir_kind(dir);
  auto& entries = out["entries"] = nlohmann::json::array();
  std::vector<fs::directory_entry> all;
  for (const auto& e : fs::directory_iterator(dir, fs::directory_options::skip_permission_denied)) all.push_back(e);
  std::sort(all.begin(), all.end(),
            [](const auto& a, const auto& b) { return a.path().filename() < b.path().filename(); });
  for (const auto& e : all) {
    std::error_code ec;
    fs::path c = fs::canonical(e.path(), ec);
    if (ec || !root.contains(c)) continue;  // dangling, or a link out of the root
    nlohmann::json j;
    j["name"] = e.path().filename().string();
    // The path as the client names it: through the link (it resolves under the root).
    j["path"] = (out["path"].get<std::string>().empty() ? "" : out["path"].get<std::string>() + "/") +
                e.path().filename().string();
    const auto st = fs::status(c, ec);
    if (fs::is_directory(st)) {
      j["kind"] = dir_kind(c);
    } else if (!fs::is_regular_file(st)) {
      j["kind"] = "other";  // a FIFO, socket or device: not opened (a FIFO would block its reader)
    } else {
      j["size"] = fs::file_size(c, ec);
      const std::string ext = c.extension().string();
      if (ext == ".mcap") {
        j["kind"] = "recording";
        try {
          owa::ReaderOptions o;
          o.warn = [](const std::string&) {};
          o.allow_non_owa = true;
          owa::Reader r(c.string(), o);
          j["duration_ns"] = r.duration();
          j["messages"] = r.message_count();
          j["topics"] = r.topic_names();
          j["profile"] = r.profile();
        } catch (const std::exception& ex) {
          j["error"] = ex.what();
        }
      } else if (ext == ".mkv" || ext == ".mp4" || ext == ".webm") {
        j["kind"] = "video";
      } else if (c.filename() == "metrics.jsonl") {
        j["kind"] = "run";
      } else {
        j["kind"] = "file";
      }
    }
    entries.push_back(std::move(j));
  }
  return dump(out);
}

namespace {

// At most max_bytes of a regular file (whole lines: a partial last line is dropped).
std::string read_lines(const std::string& path, const std::string& shown, uint64_t max_bytes, bool* truncated) {
  int fd = detail::open_regular(path, shown);
  const off_t size = ::lseek(fd, 0, SEEK_END);
  std::string buf(static_cast<size_t>(std::min<uint64_t>(size > 0 ? static_cast<uint64_t>(size) : 0, max_bytes)), '\0');
  const ssize_t n = buf.empty() ? 0 : ::pread(fd, buf.data(), buf.size(), 0);
  ::close(fd);
  if (n < 0) throw HttpError(422, "cannot read " + shown);
  buf.resize(static_cast<size_t>(n));
  *truncated = static_cast<uint64_t>(size) > buf.size();
  if (*truncated) buf.resize(buf.rfind('\n') == std::string::npos ? 0 : buf.rfind('\n') + 1);
  return buf;
}

// The recording `episode` (a path relative to media_root) under the served root, or "".
std::string episode_recording(const Root& root, const fs::path& dataset, const std::string& media_root,
                              const std::string& episode) {
  const fs::path ep(episode);
  std::vector<fs::path> tries;
  if (ep.is_absolute()) tries.push_back(ep);
  else {
    if (!media_root.empty())
      tries.push_back((fs::path(media_root).is_relative() ? dataset / media_root : fs::path(media_root)) / ep);
    for (const fs::path& r : {dataset, dataset.parent_path(), root.dir()}) tries.push_back(r / ep);
  }
  for (const auto& p : tries) {
    try {
      fs::path c = root.resolve_reference(p);
      std::error_code ec;
      if (fs::is_regular_file(c, ec)) return root.relative(c);
    } catch (const std::exception&) {
    }
  }
  return "";
}

}  // namespace

std::string event_dataset_json(const Root& root, const fs::path& dir) {
  if (!fs::is_directory(dir)) throw HttpError(400, "not a folder: " + root.relative(dir));
  bool cut = false;
  auto meta = nlohmann::json::parse(
      read_lines((dir / "meta.json").string(), root.relative(dir) + "/meta.json", 1u << 20, &cut), nullptr, false);
  if (!meta.is_object() || cut) throw HttpError(422, "meta.json is not a JSON object", root.relative(dir));
  if (meta.value("format", "") == data::kFslFormat)
    throw HttpError(400, "an FSL dataset, not an event dataset (open it as #/fsl): " + root.relative(dir));
  const std::string media_root = meta.value("mcap_root_directory", "");
  nlohmann::json out;
  out["path"] = root.relative(dir);
  out["meta"] = meta;
  auto& eps = out["episodes"] = nlohmann::json::array();
  bool truncated = false;
  std::error_code ec;
  if (fs::exists(dir / "episodes.jsonl", ec)) {
    const std::string lines = read_lines((dir / "episodes.jsonl").string(), "episodes.jsonl", 16u << 20, &truncated);
    size_t pos = 0;
    while (pos < lines.size()) {
      size_t nl = lines.find('\n', pos);
      if (nl == std::string::npos) nl = lines.size();
      auto e = nlohmann::json::parse(lines.begin() + static_cast<std::ptrdiff_t>(pos),
                                     lines.begin() + static_cast<std::ptrdiff_t>(nl), nullptr, false);
      pos = nl + 1;
      if (!e.is_object()) continue;
      if (eps.size() >= 10000) {
        truncated = true;
        break;
      }
      const std::string ep = e.value("path", "");
      e["recording"] = ep.empty() ? "" : episode_recording(root, dir, media_root, ep);
      e.erase("bad_examples");
      eps.push_back(std::move(e));
    }
  }
  out["truncated"] = truncated;
  return dump(out);
}

std::string label_files_json(const Root& root, const fs::path& except, size_t max_files) {
  nlohmann::json out;
  auto& files = out["files"] = nlohmann::json::array();
  bool truncated = false;
  std::error_code ec;
  fs::recursive_directory_iterator it(root.dir(), fs::directory_options::skip_permission_denied, ec), end;
  size_t visited = 0;
  for (; !ec && it != end; it.increment(ec)) {
    if (++visited > 200000 || files.size() >= max_files) {
      truncated = true;
      break;
    }
    if (it.depth() > 12) it.disable_recursion_pending();
    const auto& e = *it;
    std::error_code ec2;
    if (e.is_symlink(ec2)) {
      it.disable_recursion_pending();  // links are not followed (no loops, nothing outside)
      continue;
    }
    if (e.is_directory(ec2)) {
      const std::string name = e.path().filename().string();
      if (!name.empty() && name[0] == '.') it.disable_recursion_pending();
      continue;
    }
    if (!e.is_regular_file(ec2) || e.path().extension() != ".mcap") continue;
    fs::path c = fs::canonical(e.path(), ec2);
    if (ec2 || !root.contains(c) || c == except) continue;
    files.push_back(root.relative(c));
  }
  std::sort(files.begin(), files.end());
  out["truncated"] = truncated;
  return dump(out);
}

std::string compare_json(const std::string& gt, const std::string& pred, int bin_ms) {
  if (bin_ms <= 0) throw HttpError(400, "bin_ms must be positive");
  idm::EvalOptions o;
  o.bin_ms = bin_ms;
  idm::PairResult r;
  try {
    r = idm::evaluate_files(gt, pred, o);
  } catch (const idm::EvalError& e) {
    throw HttpError(422, e.what());
  }
  nlohmann::json j;
  j["metrics"] = nlohmann::json::parse(idm::metrics_json(r.metrics));
  j["start"] = r.start;
  j["end"] = r.end;
  j["bin_ms"] = bin_ms;
  return dump(j);
}

std::string run_json(const std::string& path, uint64_t offset, uint64_t max_bytes) {
  int fd = detail::open_regular(path, fs::path(path).filename().string());
  const uint64_t size = static_cast<uint64_t>(::lseek(fd, 0, SEEK_END));
  if (offset > size) offset = 0;  // the file was rewritten (a resumed run truncates it)
  std::string buf(std::min<uint64_t>(size - offset, max_bytes), '\0');
  ssize_t n = buf.empty() ? 0 : ::pread(fd, buf.data(), buf.size(), static_cast<off_t>(offset));
  ::close(fd);
  if (n < 0) throw HttpError(422, "cannot read", path);
  buf.resize(static_cast<size_t>(n));
  size_t end = buf.rfind('\n');
  end = end == std::string::npos ? 0 : end + 1;  // whole lines only: a line being written waits
  nlohmann::json out;
  auto& recs = out["records"] = nlohmann::json::array();
  size_t pos = 0;
  while (pos < end) {
    size_t nl = buf.find('\n', pos);
    auto j = nlohmann::json::parse(buf.begin() + static_cast<std::ptrdiff_t>(pos),
                                   buf.begin() + static_cast<std::ptrdiff_t>(nl), nullptr, false);
    if (j.is_object()) recs.push_back(std::move(j));
    pos = nl + 1;
  }
  out["offset"] = offset + end;
  out["size"] = size;
  return dump(out);
}

namespace {

// The files of an FSL dataset (data/fsl_dataset.hpp).
constexpr const char* kFslFiles[] = {"meta.json",          "vocab.json",      "tokens.npy",
                                     "attention_mask.npy", "sequences.jsonl", "episodes.jsonl"};

// Identity and version of the dataset's files (device, inode, size, mtime of each); also refuses
// a dataset whose files are not regular (a FIFO would block the reader).
std::string fsl_stamp(const std::string& dir) {
  std::string stamp;
  for (const char* name : kFslFiles) {
    const std::string p = dir + "/" + name;
    struct stat st {};
    if (::stat(p.c_str(), &st) != 0) {
      stamp += "-|";
      continue;  // FslDataset names what is missing
    }
    if (!S_ISREG(st.st_mode)) throw HttpError(422, std::string("not a regular file: ") + name, dir);
    stamp += std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino) + ":" + std::to_string(st.st_size) + ":" +
             std::to_string(st.st_mtim.tv_sec) + "." + std::to_string(st.st_mtim.tv_nsec) + "|";
  }
  return stamp;
}

}  // namespace

std::shared_ptr<data::FslDataset> FslCache::open(const std::string& dir) {
  const std::string stamp = fsl_stamp(dir);
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = open_.begin(); it != open_.end(); ++it)
    if (it->dir == dir) {
      if (it->stamp == stamp) return it->ds;
      open_.erase(it);  // changed since it was opened: open it again
      break;
    }
  std::shared_ptr<data::FslDataset> ds;
  try {
    ds = std::make_shared<data::FslDataset>(dir);
  } catch (const std::exception& e) {
    throw HttpError(422, e.what());
  }
  open_.push_back({dir, stamp, ds});
  if (open_.size() > 4) open_.erase(open_.begin());
  return ds;
}

std::vector<int32_t> FslCache::read_tokens(const data::FslDataset& ds, size_t index) {
  // Read with pread, never through FslDataset's mapping: a file cut short after it was mapped
  // would raise SIGBUS on the first access past its new end.
  const std::string path = ds.dir() + "/tokens.npy";
  int fd = detail::open_regular(path, "tokens.npy");
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  unsigned char h[12] = {};
  if (::pread(fd, h, sizeof h, 0) != static_cast<ssize_t>(sizeof h) || std::memcmp(h, "\x93NUMPY", 6) != 0)
    throw HttpError(422, "tokens.npy: not a .npy file any more (changed while served?)", ds.dir());
  const uint64_t data_offset = h[6] == 1 ? 10 + (h[8] | (h[9] << 8))
                                         : 12 + (h[8] | (h[9] << 8) | (h[10] << 16) | (uint64_t(h[11]) << 24));
  const uint64_t row = static_cast<uint64_t>(ds.seq_len()) * sizeof(int32_t);
  std::vector<int32_t> out(static_cast<size_t>(ds.seq_len()));
  const ssize_t n = ::pread(fd, out.data(), row, static_cast<off_t>(data_offset + index * row));
  if (n != static_cast<ssize_t>(row))
    throw HttpError(422, "tokens.npy: shorter than its header says (changed while served?)", ds.dir());
  return out;
}

std::string FslCache::summary_json(const std::string& dir) {
  auto ds = open(dir);
  nlohmann::json j;
  j["meta"] = ds->meta();
  j["num_sequences"] = ds->size();
  j["seq_len"] = ds->seq_len();
  auto& eps = j["episodes"] = nlohmann::json::array();
  for (const auto& e : ds->episodes())
    eps.push_back({{"index", e.value("index", 0)},
                   {"path", e.value("path", "")},
                   {"first_sequence", e.value("first_sequence", 0)},
                   {"num_sequences", e.value("num_sequences", 0)}});
  return dump(j);
}

std::string FslCache::sequence_json(const Root& root, const std::string& dir, size_t index) {
  auto ds = open(dir);
  if (index >= ds->size()) throw HttpError(404, "no sequence " + std::to_string(index), dir);
  const auto& info = ds->sequence(index);
  nlohmann::json j;
  j["index"] = index;
  j["episode"] = info.episode;
  j["num_tokens"] = info.num_tokens;
  j["num_events"] = info.num_events;
  const auto toks = read_tokens(*ds, index);
  auto& tj = j["tokens"] = nlohmann::json::array();
  const auto& vocab = ds->vocabulary();
  for (size_t i = 0; i < info.num_tokens && i < toks.size(); ++i) {
    const std::string* t = vocab.token(toks[i]);
    tj.push_back({toks[i], t ? *t : ""});
  }
  // Frame uris resolve as the frame loader resolves them (data/frame_loader.hpp): absolute as
  // they are, relative ones against media_root / dirname(episode path), media_root being the
  // meta.json's (the event dataset's mcap_root_directory, absolute). A dataset moved together
  // with its recordings no longer matches its media_root: then the dataset's folder, its parent
  // and the served folder are tried as the root, in that order.
  std::vector<fs::path> episode_dirs;
  if (info.episode < ds->episodes().size()) {
    const fs::path ep = ds->episodes()[info.episode].value("path", "");
    if (ep.is_absolute()) {
      episode_dirs.push_back(ep.parent_path());
    } else {
      const auto& meta = ds->meta();
      fs::path media_root = meta.is_object() && meta.contains("media_root") && meta["media_root"].is_string()
                                ? fs::path(meta["media_root"].get<std::string>())
                                : fs::path();
      if (!media_root.empty())
        episode_dirs.push_back((media_root.is_relative() ? fs::path(dir) / media_root : media_root) / ep.parent_path());
      for (const fs::path& r : {fs::path(dir), fs::path(dir).parent_path(), root.dir()})
        episode_dirs.push_back(r / ep.parent_path());
    }
  }
  auto& fj = j["frames"] = nlohmann::json::array();
  for (const auto& f : info.frames) {
    std::string video, why;
    fs::path p = f.uri;
    if (f.uri.rfind("file://", 0) == 0) p = f.uri.substr(7);
    std::vector<fs::path> candidates;
    if (p.is_absolute()) candidates.push_back(p);
    else
      for (const auto& d : episode_dirs) candidates.push_back(d / p);
    for (const auto& c : candidates) {
      try {
        video = root.relative(root.resolve_reference(c));
        break;
      } catch (const std::exception& e) {
        if (why.empty()) why = e.what();
      }
    }
    nlohmann::json fr = {{"uri", f.uri}, {"pts_ns", f.pts_ns}, {"video", video}};
    if (video.empty()) fr["error"] = why.empty() ? "the episode has no recording path" : why;
    fj.push_back(std::move(fr));
  }
  return dump(j);
}

}  // namespace d2e::view
