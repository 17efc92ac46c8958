// Training-time frame loading for an FSL dataset.
//
//   data::FslDataset ds("fsl/");
//   data::FrameLoader loader(ds, {.width = 224, .height = 224, .batch_size = 8, .workers = 2});
//   while (auto batch = loader.next()) {          // batches in order, prefetched in the background
//     for (size_t s = 0; s < batch->sequences.size(); ++s)
//       for (size_t j = 0; j < batch->num_frames(s); ++j) use(batch->frame(s, j));  // H*W*3 RGB bytes
//   }
//
// Each worker thread owns a media::BatchDecoder and loads whole batches; every sequence's frames
// go to the decoder in one decode() call (one pass per video stretch, see media/batch_decoder.hpp),
// resized to width x height. Up to `prefetch` batches are decoded ahead of the consumer. Batches
// come back in order whatever the number of workers, with identical pixels.
//
// Frame uris are resolved as OWA does for MediaRefs: absolute paths and file:// URIs as they are;
// relative ones against the folder of the episode's recording, i.e. media_root / dirname(episode
// path). media_root defaults to the dataset's meta.json "media_root" (the event dataset's
// mcap_root_directory, recorded by `owl data fsl`), else the working directory.
//
// Missing or unreadable media: with on_missing == Error, next() throws the first failure (file,
// pts, reason); with Skip the frame is zero-filled, and counted and described in the batch
// (missing_frames, errors) and in stats().
#pragma once

#include "data/fsl.hpp"
#include "data/fsl_dataset.hpp"
#include "media/image.hpp"

#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

namespace d2e::data {

struct FrameLoaderOptions {
  int width = 224, height = 224;
  d2e::media::PixelFormat format = d2e::media::PixelFormat::RGB24;
  size_t batch_size = 8;
  unsigned workers = 2;
  size_t prefetch = 4;                    // batches decoded ahead
  std::optional<std::string> media_root;  // default: the dataset's meta.json media_root
  BadEventPolicy on_missing = BadEventPolicy::Error;
  int decoder_threads = 1;  // libavcodec threads per open file
  double gap_threshold_s = 2.0;
};

struct FrameBatch {
  size_t index = 0;               // batch number
  std::vector<size_t> sequences;  // dataset rows
  int width = 0, height = 0, channels = 3;
  std::vector<uint32_t> frame_offset;  // per sequence, first frame; size sequences+1
  d2e::media::PixelBuffer pixels;      // [frames, height, width, channels] (pooled memory)
  uint64_t missing_frames = 0;
  std::vector<std::string> errors;  // one per missing frame
  size_t num_frames() const { return frame_offset.empty() ? 0 : frame_offset.back(); }
  size_t num_frames(size_t s) const { return frame_offset[s + 1] - frame_offset[s]; }
  size_t frame_bytes() const { return static_cast<size_t>(width) * height * channels; }
  std::span<const uint8_t> frame(size_t s, size_t j) const {
    return {pixels.data() + (frame_offset[s] + j) * frame_bytes(), frame_bytes()};
  }
};

struct FrameLoaderStats {
  uint64_t batches = 0, sequences = 0, frames = 0, missing_frames = 0;
};

class FrameLoader {
 public:
  // `order`: dataset rows in the order to load them (empty: all rows in order).
  FrameLoader(const FslDataset& ds, FrameLoaderOptions options = {}, std::vector<size_t> order = {});
  ~FrameLoader();
  FrameLoader(const FrameLoader&) = delete;
  FrameLoader& operator=(const FrameLoader&) = delete;

  // The next batch, or nullopt at the end. Throws on a missing frame under on_missing == Error.
  std::optional<FrameBatch> next();
  size_t num_batches() const { return num_batches_; }
  FrameLoaderStats stats() const;

  // The path a frame of an episode is read from.
  std::string resolve(const Frame& f, uint32_t episode) const;

 private:
  void work();
  FrameBatch load(size_t b, void* decoder);

  const FslDataset& ds_;
  FrameLoaderOptions opt_;
  std::vector<size_t> order_;
  std::vector<std::string> episode_dirs_;
  size_t num_batches_ = 0;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  size_t next_claim_ = 0, next_out_ = 0;
  bool stop_ = false;
  std::map<size_t, FrameBatch> ready_;
  std::map<size_t, std::string> failed_;
  FrameLoaderStats stats_;
  std::vector<std::thread> threads_;
};

}  // namespace d2e::data
