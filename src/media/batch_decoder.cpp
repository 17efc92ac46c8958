#include "media/batch_decoder.hpp"

#include <map>

namespace d2e::media {

std::string uri_to_path(const std::string& uri) {
  if (uri.rfind("file://", 0) == 0) return uri.substr(7);
  if (uri.rfind("data:", 0) == 0) throw MediaError(uri.substr(0, 32), "embedded data: URIs are images, not videos");
  auto colon = uri.find("://");
  if (colon != std::string::npos && colon > 0 && uri.find('/') > colon)
    throw MediaError(uri, "unsupported URI scheme '" + uri.substr(0, colon) + "' (only local files)");
  return uri;
}

BatchDecoder::BatchDecoder(BatchOptions options) : opts_(options) {
  if (opts_.cache_size == 0) opts_.cache_size = 1;
}

BatchDecoder::~BatchDecoder() = default;

VideoReader& BatchDecoder::reader(const std::string& uri) {
  std::string path = uri_to_path(uri);
  for (auto it = lru_.begin(); it != lru_.end(); ++it) {
    if (it->path == path) {
      ++hits_;
      lru_.splice(lru_.begin(), lru_, it);
      return *lru_.front().reader;
    }
  }
  ++opens_;
  auto r = std::make_unique<VideoReader>(path, ReaderOptions{opts_.threads, opts_.io_buffer});
  lru_.push_front({path, std::move(r)});
  while (lru_.size() > opts_.cache_size) {
    auto s = lru_.back().reader->stats();
    closed_.bytes_read += s.bytes_read;
    closed_.frames_decoded += s.frames_decoded;
    closed_.seeks += s.seeks;
    lru_.pop_back();
  }
  return *lru_.front().reader;
}

std::vector<FrameResult> BatchDecoder::decode(std::span<const FrameRequest> requests) {
  std::vector<FrameResult> out(requests.size());
  // Group by file, in order of first appearance.
  std::map<std::string, size_t> group_of;
  std::vector<std::pair<std::string, std::vector<size_t>>> groups;
  for (size_t i = 0; i < requests.size(); ++i) {
    auto [it, fresh] = group_of.emplace(requests[i].uri, groups.size());
    if (fresh) groups.push_back({requests[i].uri, {}});
    groups[it->second].second.push_back(i);
  }
  PlaybackOptions pb{opts_.gap_threshold_s, opts_.adaptive_seek, opts_.stop_at_exact_time};
  for (auto& [uri, idx] : groups) {
    std::vector<int64_t> times;
    times.reserve(idx.size());
    for (size_t i : idx) times.push_back(requests[i].pts_ns);
    try {
      VideoReader& r = reader(uri);
      auto res = r.try_frames_at(times, opts_.format, pb);
      for (size_t k = 0; k < idx.size(); ++k) out[idx[k]] = std::move(res[k]);
    } catch (const MediaError& e) {
      for (size_t k = 0; k < idx.size(); ++k) {
        out[idx[k]].reason = e.reason();
        out[idx[k]].error = MediaError(e.path(), e.reason(), times[k]).what();
      }
    } catch (const std::exception& e) {
      for (size_t k = 0; k < idx.size(); ++k) {
        out[idx[k]].reason = e.what();
        out[idx[k]].error = MediaError(uri, e.what(), times[k]).what();
      }
    }
  }
  return out;
}

BatchStats BatchDecoder::stats() const {
  BatchStats s = closed_;
  for (const auto& e : lru_) {
    auto r = e.reader->stats();
    s.bytes_read += r.bytes_read;
    s.frames_decoded += r.frames_decoded;
    s.seeks += r.seeks;
  }
  s.opens = opens_;
  s.cache_hits = hits_;
  return s;
}

void BatchDecoder::clear_cache() {
  for (const auto& e : lru_) {
    auto r = e.reader->stats();
    closed_.bytes_read += r.bytes_read;
    closed_.frames_decoded += r.frames_decoded;
    closed_.seeks += r.seeks;
  }
  lru_.clear();
}

}  // namespace d2e::media
