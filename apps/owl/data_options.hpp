// Options shared by the `owl data` subcommands that build a vocabulary (fsl, vocab).
#pragma once

#include "command.hpp"

#include "data/factorized.hpp"
#include "data/vocabulary.hpp"

#include <memory>
#include <string>

namespace owl {

struct VocabOptions {
  std::string preset = "internvl3";
  int image_tokens = -1;
  std::string host_tokenizer;
  int pad_id = -1;

  void add(CLI::App& app) {
    app.add_option("--image-preset", preset,
                   "image token preset: internvl3 (<img>, 256 x <IMG_CONTEXT>, </img>) or smolvlm")
        ->check(CLI::IsMember({"internvl3", "smolvlm"}))
        ->capture_default_str();
    app.add_option("--image-tokens", image_tokens,
                   "image-context tokens per frame (default: the preset's, 256 for internvl3)")
        ->check(CLI::Range(0, 1 << 20));
    app.add_option(
        "--host-tokenizer", host_tokenizer,
        "Hugging Face tokenizer.json to extend: event tokens get ids after its vocabulary, as the reference does "
        "(default: a standalone vocabulary with <pad> = 0)");
    app.add_option("--pad-id", pad_id, "padding token id (default: the host's pad token, 0 standalone)")
        ->check(CLI::NonNegativeNumber);
  }
  d2e::data::FactorizedEncoder encoder() const {
    d2e::data::ImageTokenConfig img = preset == "smolvlm" ? d2e::data::ImageTokenConfig::smolvlm()
                                                          : d2e::data::ImageTokenConfig::internvl3();
    if (image_tokens >= 0) img.length = image_tokens;
    return d2e::data::FactorizedEncoder(img);
  }
  d2e::data::Vocabulary vocabulary(const d2e::data::FactorizedEncoder& enc) const {
    d2e::data::HostTokenizer host = host_tokenizer.empty()
                                        ? d2e::data::HostTokenizer::standalone()
                                        : d2e::data::HostTokenizer::from_tokenizer_json(host_tokenizer, pad_id);
    if (pad_id >= 0) host.pad_id = pad_id;
    return enc.make_vocabulary(host);
  }
};

}  // namespace owl
