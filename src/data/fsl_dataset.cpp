#include "data/fsl_dataset.hpp"

#include "data/errors.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <fstream>

namespace d2e::data {

using nlohmann::json;

namespace {

json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open (not an FSL dataset directory, or incomplete: meta.json is written last)");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: invalid JSON ({})", path, e.what()));
  }
}

std::vector<json> read_jsonl(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open");
  std::vector<json> out;
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    try {
      out.push_back(json::parse(line));
    } catch (const json::exception& e) {
      throw Error(fmt::format("{}:{}: invalid JSON ({})", path, n, e.what()));
    }
  }
  return out;
}

}  // namespace

FslDataset::FslDataset(const std::string& dir) : dir_(dir) {
  meta_ = read_json(dir + "/meta.json");
  if (!meta_.is_object() || meta_.value("format", "") != kFslFormat)
    throw Error(fmt::format("{}/meta.json: format is not {}", dir, kFslFormat));
  try {
    vocab_ = Vocabulary::from_json(read_json(dir + "/vocab.json"));
  } catch (const std::exception& e) {
    std::string what = e.what();
    if (what.rfind(dir, 0) == 0) throw;  // already names the file
    throw Error(fmt::format("{}/vocab.json: not a valid vocabulary ({})", dir, what));
  }
  int64_t n = 0;
  try {
    seq_len_ = meta_.at("seq_len").get<int32_t>();
    n = meta_.at("num_sequences").get<int64_t>();
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}/meta.json: {}", dir, e.what()));
  }
  tokens_file_ = npy::Array(dir + "/tokens.npy");
  mask_file_ = npy::Array(dir + "/attention_mask.npy");
  for (auto* a : {&tokens_file_, &mask_file_})
    if (a->shape() != std::vector<int64_t>{n, seq_len_})
      throw Error(fmt::format("{}: array shape does not match meta.json ({} x {})", dir, n, seq_len_));
  tokens_ = tokens_file_.as<int32_t>("<i4");
  mask_ = mask_file_.as<uint8_t>("|u1");
  auto lines = read_jsonl(dir + "/sequences.jsonl");
  if (static_cast<int64_t>(lines.size()) != n)
    throw Error(fmt::format("{}/sequences.jsonl: {} lines, meta.json says {} sequences", dir, lines.size(), n));
  sequences_.reserve(lines.size());
  for (size_t i = 0; i < lines.size(); ++i) {
    const json& l = lines[i];
    FslSequenceInfo s;
    try {
      s.episode = l.at("episode").get<uint32_t>();
      s.num_tokens = l.at("num_tokens").get<uint32_t>();
      s.num_events = l.at("num_events").get<uint32_t>();
      for (const auto& f : l.at("frames"))
        s.frames.push_back({f.at("uri").get<std::string>(), f.at("pts_ns").get<int64_t>()});
    } catch (const json::exception& e) {
      throw Error(fmt::format("{}/sequences.jsonl:{}: {}", dir, i + 1, e.what()));
    }
    if (s.num_tokens > static_cast<uint32_t>(seq_len_))
      throw Error(fmt::format("{}/sequences.jsonl:{}: num_tokens {} > seq_len {}", dir, i + 1, s.num_tokens, seq_len_));
    sequences_.push_back(std::move(s));
  }
  episodes_ = read_jsonl(dir + "/episodes.jsonl");
}

FslInspectStats inspect_fsl(const FslDataset& ds) {
  FslInspectStats st;
  st.sequences = ds.size();
  const Vocabulary& v = ds.vocabulary();
  int32_t start = v.id("<EVENT_START>");
  int32_t type_ids[kEventKinds] = {v.id("<KEYBOARD>"), v.id("<MOUSE>"), v.id("<SCREEN>")};
  st.min_tokens = st.min_frames = UINT32_MAX;
  for (size_t i = 0; i < ds.size(); ++i) {
    auto t = ds.tokens(i);
    auto m = ds.mask(i);
    uint32_t n = 0;
    while (n < m.size() && m[n]) ++n;
    bool bad = false;
    for (size_t k = n; k < m.size(); ++k) bad |= m[k] != 0;  // mask must be 1...1 0...0
    const auto& info = ds.sequence(i);
    bad |= n != info.num_tokens;
    uint64_t screens = 0;
    for (uint32_t k = 0; k + 1 < n; ++k) {
      if (t[k] != start) continue;
      for (int kind = 0; kind < kEventKinds; ++kind)
        if (t[k + 1] == type_ids[kind]) ++st.events[kind], screens += kind == static_cast<int>(EventKind::Screen);
    }
    bad |= screens != info.frames.size();
    st.mismatches += bad;
    st.tokens += n;
    st.padding += m.size() - n;
    st.min_tokens = std::min(st.min_tokens, n);
    st.max_tokens = std::max(st.max_tokens, n);
    auto f = static_cast<uint32_t>(info.frames.size());
    st.frames += f;
    st.min_frames = std::min(st.min_frames, f);
    st.max_frames = std::max(st.max_frames, f);
  }
  if (ds.size() == 0) st.min_tokens = st.min_frames = 0;
  const json& s = ds.meta().value("stats", json::object());
  st.clamped_values = s.value("clamped_values", uint64_t{0});
  st.clamped_events = s.value("clamped_events", uint64_t{0});
  st.skipped_too_long = s.value("skipped_too_long", uint64_t{0});
  if (s.contains("skipped_bad"))
    for (auto& [k, val] : s["skipped_bad"].items()) st.skipped_bad += val.get<uint64_t>();
  return st;
}

}  // namespace d2e::data
