#include "data/fsl_dataset.hpp"

#include "data/errors.hpp"
#include "util/json_integer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <climits>
#include <cstdint>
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
    auto sl = json_integer<int32_t>(meta_.at("seq_len"));
    auto ns = json_integer<int64_t>(meta_.at("num_sequences"));
    if (!sl || *sl < 1 || !ns || *ns < 0)
      throw Error(fmt::format("{}/meta.json: seq_len {} and num_sequences {}: positive integers expected", dir,
                              meta_.at("seq_len").dump().substr(0, 40),
                              meta_.at("num_sequences").dump().substr(0, 40)));
    seq_len_ = *sl;
    n = *ns;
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
  // sequences.jsonl: one line parsed at a time (its JSON form is several times the size of the result)
  const std::string seq_path = dir + "/sequences.jsonl";
  std::ifstream seq_in(seq_path);
  if (!seq_in) throw Error(seq_path + ": cannot open");
  auto u32 = [&](const json& l, const char* key, size_t line) {
    const json& v = l.at(key);
    if (!v.is_number_unsigned() || v.get<uint64_t>() > UINT32_MAX)
      throw Error(fmt::format("{}:{}: {}: an integer from 0 to {} expected, got {}", seq_path, line, key, UINT32_MAX,
                              v.dump()));
    return v.get<uint32_t>();
  };
  std::string text;
  size_t line_no = 0;
  while (std::getline(seq_in, text)) {
    ++line_no;
    if (text.empty()) continue;
    if (static_cast<int64_t>(sequences_.size()) >= n)
      throw Error(fmt::format("{}: more lines than the {} sequences meta.json says", seq_path, n));
    FslSequenceInfo s;
    try {
      json l;
      try {
        l = json::parse(text);
      } catch (const json::exception& e) {
        throw Error(fmt::format("{}:{}: invalid JSON ({})", seq_path, line_no, e.what()));
      }
      s.episode = u32(l, "episode", line_no);
      s.num_tokens = u32(l, "num_tokens", line_no);
      s.num_events = u32(l, "num_events", line_no);
      const json& frames = l.at("frames");
      if (!frames.is_array())
        throw Error(fmt::format("{}:{}: frames: an array expected, got {}", seq_path, line_no, frames.type_name()));
      // every frame is at least one token of the sequence
      if (frames.size() > s.num_tokens)
        throw Error(fmt::format("{}:{}: {} frames for {} tokens (each frame takes tokens of the sequence)", seq_path,
                                line_no, frames.size(), s.num_tokens));
      s.frames.reserve(frames.size());
      for (const auto& f : frames) {
        auto pts = json_integer<int64_t>(f.at("pts_ns"));
        if (!pts)
          throw Error(fmt::format("{}:{}: frames: pts_ns {} is not a 64-bit integer", seq_path, line_no,
                                  f.at("pts_ns").dump().substr(0, 40)));
        s.frames.push_back({f.at("uri").get<std::string>(), *pts});
      }
    } catch (const json::exception& e) {
      throw Error(fmt::format("{}:{}: {}", seq_path, line_no, e.what()));
    }
    if (s.num_tokens > static_cast<uint32_t>(seq_len_))
      throw Error(fmt::format("{}:{}: num_tokens {} > seq_len {}", seq_path, line_no, s.num_tokens, seq_len_));
    sequences_.push_back(std::move(s));
  }
  if (static_cast<int64_t>(sequences_.size()) != n)
    throw Error(fmt::format("{}: {} lines, meta.json says {} sequences", seq_path, sequences_.size(), n));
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
