// Batch decoding of video frames for training ("adaptive batch decoding").
//
// Usage:
//   d2e::media::BatchDecoder dec({.format = {d2e::media::PixelFormat::RGB24, 224, 224}});
//   std::vector<d2e::media::FrameRequest> reqs = {{"a.mkv", 0}, {"b.mkv", 5'000'000'000}, {"a.mkv", 33'000'000}};
//   std::vector<d2e::media::FrameResult> out = dec.decode(reqs);   // same order as reqs
//   for (auto& r : out) if (r.ok()) use(r.image->data); else log(r.error);
//
// Requests may come in any order and repeat. They are grouped by file, sorted by time and split
// where consecutive times are more than gap_threshold_s apart; each stretch gets one seek to the
// keyframe before it and is decoded forward once, seeking over a keyframe instead of decoding
// through a long gap (see VideoReader). Frame selection is MediaRef's: the last frame with
// pts <= pts_ns. Pixels equal those of decoding each request alone. A bad request (missing or
// corrupt file, time outside the video) gets its own error; the others still decode. Open files
// are kept in an LRU cache of cache_size readers. URIs are paths (or file:// URIs); relative
// paths are resolved against the working directory by the caller's choice. Not thread-safe:
// use one BatchDecoder per worker.
#pragma once

#include "media/video_reader.hpp"

#include <cstdint>
#include <list>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace d2e::media {

struct FrameRequest {
  std::string uri;
  int64_t pts_ns = 0;
};

struct BatchOptions {
  FrameFormat format;  // RGB24 or BGRA; width/height 0 = native size
  double gap_threshold_s = 2.0;
  bool adaptive_seek = true;
  bool stop_at_exact_time = true;  // see PlaybackOptions
  int threads = 1;                 // decoder threads per file (0 = libavcodec's choice)
  size_t cache_size = 10;          // open files kept
  int io_buffer = 32768;
};

struct BatchStats {
  uint64_t bytes_read = 0;  // over all files, including evicted ones
  uint64_t frames_decoded = 0;
  uint64_t seeks = 0;
  uint64_t opens = 0;
  uint64_t cache_hits = 0;
};

class BatchDecoder {
 public:
  explicit BatchDecoder(BatchOptions options = {});
  ~BatchDecoder();

  std::vector<FrameResult> decode(std::span<const FrameRequest> requests);

  // The reader for a file, from the cache (opened if needed). Throws MediaError.
  VideoReader& reader(const std::string& uri);

  BatchStats stats() const;
  const BatchOptions& options() const { return opts_; }
  void clear_cache();

 private:
  struct Entry {
    std::string path;
    std::unique_ptr<VideoReader> reader;
  };
  BatchOptions opts_;
  std::list<Entry> lru_;  // front = most recently used
  BatchStats closed_;     // counters of evicted readers
  uint64_t opens_ = 0, hits_ = 0;
};

// "file:///x/y.mkv" -> "/x/y.mkv"; plain paths unchanged; other schemes throw MediaError.
std::string uri_to_path(const std::string& uri);

}  // namespace d2e::media
