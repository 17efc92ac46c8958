#include "data/vocabulary.hpp"

#include "data/errors.hpp"
#include "util/json_integer.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>

namespace d2e::data {

using nlohmann::json;

HostTokenizer HostTokenizer::standalone() {
  HostTokenizer h;
  h.name = "standalone";
  h.size = 1;
  h.existing.emplace("<pad>", 0);
  h.pad_id = 0;
  return h;
}

HostTokenizer HostTokenizer::from_tokenizer_json(const std::string& path, int32_t pad_id) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open tokenizer file");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: not a valid tokenizer.json ({})", path, e.what()));
  }
  HostTokenizer h;
  h.name = path;
  int64_t max_id = -1;
  auto add = [&](const std::string& tok, int64_t id) {
    if (id < 0 || id > INT32_MAX) throw Error(fmt::format("{}: token id {} out of range", path, id));
    h.existing[tok] = static_cast<int32_t>(id);
    max_id = std::max(max_id, id);
  };
  auto id_of = [&](const json& v, const std::string& tok) -> int64_t {
    auto id = json_integer<int32_t>(v);
    if (!id)
      throw Error(fmt::format("{}: token {:?}: id {} is not an integer from 0 to {}", path, tok, v.dump().substr(0, 40),
                              INT32_MAX));
    return *id;
  };
  try {
    if (j.contains("model") && j["model"].contains("vocab")) {
      const json& v = j["model"]["vocab"];
      if (v.is_object()) {
        for (auto it = v.begin(); it != v.end(); ++it) add(it.key(), id_of(it.value(), it.key()));
      } else if (v.is_array()) {  // Unigram: [[token, score], ...], id = position
        for (size_t i = 0; i < v.size(); ++i) add(v[i].at(0).get<std::string>(), static_cast<int64_t>(i));
      }
    }
    if (j.contains("added_tokens"))
      for (const auto& t : j["added_tokens"])
        add(t.at("content").get<std::string>(), id_of(t.at("id"), t.at("content").get<std::string>()));
  } catch (const json::exception& e) {
    throw Error(fmt::format("{}: unexpected tokenizer.json layout ({})", path, e.what()));
  }
  if (max_id < 0) throw Error(path + ": tokenizer.json has no vocabulary (model.vocab / added_tokens)");
  h.size = max_id + 1;
  if (pad_id >= 0) {
    h.pad_id = pad_id;
  } else {
    h.pad_id = 0;
    for (const char* name : {"<pad>", "<|endoftext|>", "</s>", "<|im_end|>"}) {
      auto it = h.existing.find(name);
      if (it != h.existing.end()) {
        h.pad_id = it->second;
        break;
      }
    }
  }
  return h;
}

Vocabulary::Vocabulary(std::vector<std::string> tokens, const HostTokenizer& host) {
  std::sort(tokens.begin(), tokens.end());  // byte order == code-point order for these ASCII tokens
  tokens.erase(std::unique(tokens.begin(), tokens.end()), tokens.end());
  sorted_ = std::move(tokens);
  host_name_ = host.name;
  host_size_ = host.size;
  pad_id_ = host.pad_id;
  int64_t next = host.size;
  ids_.resize(sorted_.size());
  for (size_t i = 0; i < sorted_.size(); ++i) {
    auto it = host.existing.find(sorted_[i]);
    if (it != host.existing.end()) {
      ids_[i] = it->second;
    } else {
      if (next > INT32_MAX) throw Error("vocabulary: ids exceed int32");
      ids_[i] = static_cast<int32_t>(next++);
      ++added_;
    }
  }
  size_after_ = next;
  index();
  // Padding must not be an event token: padded positions would decode as events.
  for (size_t i = 0; i < sorted_.size(); ++i)
    if (ids_[i] == pad_id_ && sorted_[i] != "<pad>")
      throw Error(
          fmt::format("vocabulary: pad id {} is the id of event token {} (event tokens have ids {}..{}); "
                      "choose another --pad-id",
                      pad_id_, sorted_[i], host_size_, size_after_ - 1));
}

void Vocabulary::index() {
  by_token_.clear();
  by_id_.clear();
  for (size_t i = 0; i < sorted_.size(); ++i) {
    by_token_[sorted_[i]] = ids_[i];
    if (!by_id_.emplace(ids_[i], static_cast<uint32_t>(i)).second)
      throw Error(fmt::format("vocabulary: id {} is used by two tokens", ids_[i]));
  }
}

bool Vocabulary::find(std::string_view token, int32_t& id) const {
  auto it = by_token_.find(std::string(token));
  if (it == by_token_.end()) return false;
  id = it->second;
  return true;
}

int32_t Vocabulary::id(std::string_view token) const {
  int32_t id;
  if (!find(token, id)) throw Error(fmt::format("vocabulary: token {} is not in the vocabulary", token));
  return id;
}

const std::string* Vocabulary::token(int32_t id) const {
  auto it = by_id_.find(id);
  return it == by_id_.end() ? nullptr : &sorted_[it->second];
}

json Vocabulary::to_json() const {
  json toks = json::array();
  for (size_t i = 0; i < sorted_.size(); ++i)
    toks.push_back({{"token", sorted_[i]}, {"id", ids_[i]}, {"added", ids_[i] >= host_size_}});
  return {{"format", "d2e-vocab/1"}, {"host", host_name_},    {"host_size", host_size_},  {"size", size_after_},
          {"pad_token_id", pad_id_}, {"added_count", added_}, {"tokens", std::move(toks)}};
}

Vocabulary Vocabulary::from_json(const json& j) {
  Vocabulary v;
  try {
    if (j.at("format") != "d2e-vocab/1") throw Error("vocabulary: unknown format " + j.at("format").dump());
    v.host_name_ = j.at("host").get<std::string>();
    auto integer = [](const json& x, const char* what) {
      auto i = json_integer<int32_t>(x);
      if (!i) throw Error(fmt::format("vocabulary file: {} {} is not a 32-bit integer", what, x.dump().substr(0, 40)));
      return *i;
    };
    v.host_size_ = integer(j.at("host_size"), "host_size");
    v.size_after_ = integer(j.at("size"), "size");
    v.pad_id_ = integer(j.at("pad_token_id"), "pad_token_id");
    for (const auto& t : j.at("tokens")) {
      v.sorted_.push_back(t.at("token").get<std::string>());
      v.ids_.push_back(integer(t.at("id"), "token id"));
      if (v.ids_.back() >= v.host_size_) ++v.added_;
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("vocabulary file: ") + e.what());
  }
  if (!std::is_sorted(v.sorted_.begin(), v.sorted_.end()))
    throw Error("vocabulary file: tokens not in code-point order");
  v.index();
  return v;
}

}  // namespace d2e::data
