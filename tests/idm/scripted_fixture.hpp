// Test helpers for the Algorithm 1 loop over a scripted model (labeler and segment tests): black
// frames, a vocabulary in a temporary folder, the scripted model's config, and event encoding.
#pragma once

#include "idm/labeler.hpp"
#include "idm/scripted_model.hpp"
#include "idm_test_util.hpp"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace idm_test {

struct BlackFrames : d2e::idm::FrameSource {
  int size;
  explicit BlackFrames(int s) : size(s) {}
  std::vector<uint8_t> next_frame(size_t) override {
    return std::vector<uint8_t>(static_cast<size_t>(size) * size * 3, 0);
  }
  std::unique_ptr<FrameSource> clone() const override { return std::make_unique<BlackFrames>(size); }
};

struct ScriptedFixture {
  TempDir dir;
  std::string vocab = write_vocab(dir);
  d2e::idm::ScriptedModelConfig cfg(bool true_ts, int k = 4) {
    d2e::idm::ScriptedModelConfig c;
    c.vocab_path = vocab;
    c.image_tokens = k;
    c.true_timestamps = true_ts;
    return c;
  }
};

inline std::vector<int32_t> enc(const d2e::idm::ScriptedModel& m, const d2e::data::Event& e) {
  return m.ids().encode(e);
}

}  // namespace idm_test
