// Token vocabularies and their integer ids.
//
// The event encoders produce token *strings* (`<EVENT_START>`, `<VK_65>`, ...). A Vocabulary
// gives each of them an id the way the reference extends a Hugging Face tokenizer
// (owa-data `expand_tokenizer_for_events`): the event tokens plus the three image tokens are
// sorted in code-point order, tokens the host tokenizer already has keep their ids, and the
// others get consecutive ids starting at the host's size (`tokenizer.add_tokens(sorted(vocab))`).
//
// Without a host tokenizer d2e uses a standalone vocabulary: id 0 is `<pad>`, then the tokens
// in code-point order (so, with the factorized encoder and InternVL3 image tokens, 1 + 294 ids).
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace d2e::data {

// How a screen event's placeholder is expanded into image tokens (reference ImageTokenConfig).
struct ImageTokenConfig {
  std::string prefix = "<img>";
  std::string token = "<IMG_CONTEXT>";
  int length = 256;  // image-context tokens per frame (256 = one 448x448 InternVL3 tile)
  std::string suffix = "</img>";
  std::string placeholder = "<fake_image_placeholder>";

  static ImageTokenConfig internvl3() { return {}; }
  static ImageTokenConfig smolvlm() {
    return {"<fake_token_around_image><global-img>", "<image>", 64, "<fake_token_around_image>",
            "<fake_image_placeholder>"};
  }
  bool operator==(const ImageTokenConfig&) const = default;

  // Appends the non-empty image tokens (prefix, token, suffix) to a vocabulary list.
  void append_tokens(std::vector<std::string>& tokens) const {
    for (const auto* s : {&prefix, &token, &suffix})
      if (!s->empty()) tokens.push_back(*s);
  }
};

// The vocabulary of an existing (host) tokenizer, as far as id assignment needs it.
struct HostTokenizer {
  std::string name;
  int64_t size = 0;                                   // len(tokenizer) before expansion
  std::unordered_map<std::string, int32_t> existing;  // tokens it already has (only ours matter)
  int32_t pad_id = 0;

  // Reads a Hugging Face tokenizer.json (model.vocab as object or Unigram list, plus
  // added_tokens). size = largest id + 1. pad_id = `pad_id` if >= 0, else the id of a token
  // named like "<pad>", "<|endoftext|>", "</s>" if present, else 0.
  static HostTokenizer from_tokenizer_json(const std::string& path, int32_t pad_id = -1);
  // The standalone host: just `<pad>` with id 0.
  static HostTokenizer standalone();
};

class Vocabulary {
 public:
  Vocabulary() = default;
  // tokens: every token the encoder and image config can emit (duplicates are ignored).
  Vocabulary(std::vector<std::string> tokens, const HostTokenizer& host);

  // The id of a token; throws data::Error if it is not in the vocabulary.
  int32_t id(std::string_view token) const;
  bool find(std::string_view token, int32_t& id) const;
  // The token with this id, or nullptr if the id is not one of ours (host text token, pad).
  const std::string* token(int32_t id) const;
  int32_t pad_id() const { return pad_id_; }
  int64_t host_size() const { return host_size_; }
  const std::string& host_name() const { return host_name_; }
  int64_t size_after_expansion() const { return size_after_; }
  // Tokens in code-point order, and how many the host did not have (the number added).
  const std::vector<std::string>& sorted_tokens() const { return sorted_; }
  size_t added_count() const { return added_; }

  // The vocabulary file: {"format":"d2e-vocab/1", host, host_size, pad_token_id,
  //   "tokens":[{"token":..,"id":..,"added":bool}, ...] in code-point order}.
  nlohmann::json to_json() const;
  static Vocabulary from_json(const nlohmann::json& j);

 private:
  std::vector<std::string> sorted_;
  std::vector<int32_t> ids_;  // ids_[i] is the id of sorted_[i]
  std::unordered_map<std::string, int32_t> by_token_;
  std::unordered_map<int32_t, uint32_t> by_id_;  // id -> index in sorted_
  std::string host_name_;
  int64_t host_size_ = 0, size_after_ = 0;
  int32_t pad_id_ = 0;
  size_t added_ = 0;
  void index();
};

}  // namespace d2e::data
