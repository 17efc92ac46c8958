#include "data/frame_loader.hpp"

#include "data/errors.hpp"
#include "media/batch_decoder.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <numeric>

namespace fs = std::filesystem;

namespace d2e::data {

FrameLoader::FrameLoader(const FslDataset& ds, FrameLoaderOptions options, std::vector<size_t> order)
    : ds_(ds), opt_(std::move(options)), order_(std::move(order)) {
  if (opt_.width <= 0 || opt_.height <= 0) throw Error("frame loader: width and height must be positive");
  if (opt_.batch_size == 0) throw Error("frame loader: batch_size must be positive");
  if (order_.empty()) {
    order_.resize(ds.size());
    std::iota(order_.begin(), order_.end(), size_t{0});
  }
  for (size_t r : order_)
    if (r >= ds.size())
      throw Error(fmt::format("frame loader: row {} outside the dataset ({} sequences)", r, ds.size()));
  std::string root = opt_.media_root ? *opt_.media_root : ds.meta().value("media_root", std::string());
  for (const auto& e : ds.episodes()) {
    fs::path p = fs::path(root) / fs::path(e.value("path", std::string())).parent_path();
    episode_dirs_.push_back(p.generic_string());
  }
  num_batches_ = (order_.size() + opt_.batch_size - 1) / opt_.batch_size;
  unsigned n = std::max(1u, opt_.workers);
  for (unsigned i = 0; i < n; ++i) threads_.emplace_back([this] { work(); });
}

FrameLoader::~FrameLoader() {
  {
    std::lock_guard lk(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

std::string FrameLoader::resolve(const Frame& f, uint32_t episode) const {
  const std::string& u = f.uri;
  if (u.rfind("file://", 0) == 0 || (!u.empty() && u[0] == '/')) return u;
  if (episode >= episode_dirs_.size() || episode_dirs_[episode].empty()) return u;
  return (fs::path(episode_dirs_[episode]) / u).generic_string();
}

FrameBatch FrameLoader::load(size_t b, void* decoder_ptr) {
  auto& dec = *static_cast<d2e::media::BatchDecoder*>(decoder_ptr);
  FrameBatch out;
  out.index = b;
  out.width = opt_.width, out.height = opt_.height;
  out.channels = d2e::media::bytes_per_pixel(opt_.format);
  size_t lo = b * opt_.batch_size, hi = std::min(order_.size(), lo + opt_.batch_size);
  out.frame_offset.push_back(0);
  size_t total = 0;
  for (size_t i = lo; i < hi; ++i) total += ds_.sequence(order_[i]).frames.size();
  out.pixels.resize(total * out.frame_bytes());
  std::vector<d2e::media::FrameRequest> reqs;
  size_t k = 0;
  for (size_t i = lo; i < hi; ++i) {
    size_t row = order_[i];
    const auto& seq = ds_.sequence(row);
    out.sequences.push_back(row);
    reqs.clear();
    for (const auto& f : seq.frames) reqs.push_back({resolve(f, seq.episode), f.pts_ns});
    auto res = dec.decode(reqs);  // one pass for the whole sequence
    for (size_t j = 0; j < res.size(); ++j, ++k) {
      uint8_t* dst = out.pixels.data() + k * out.frame_bytes();
      if (res[j].ok() && res[j].image->data.size() == out.frame_bytes()) {
        std::memcpy(dst, res[j].image->data.data(), out.frame_bytes());
      } else {
        std::string why = res[j].ok() ? fmt::format("decoded frame has {} bytes, expected {}",
                                                    res[j].image->data.size(), out.frame_bytes())
                                      : res[j].error;
        std::string msg = fmt::format("sequence {} frame {} ({} @ pts_ns {}): {}", row, j, reqs[j].uri, reqs[j].pts_ns,
                                      why);
        if (opt_.on_missing == BadEventPolicy::Error) throw Error("frame loader: " + msg);
        std::memset(dst, 0, out.frame_bytes());
        out.missing_frames++;
        out.errors.push_back(msg);
      }
    }
    out.frame_offset.push_back(static_cast<uint32_t>(k));
  }
  return out;
}

void FrameLoader::work() {
  d2e::media::BatchOptions bo;
  bo.format = {opt_.format, opt_.width, opt_.height};
  bo.threads = opt_.decoder_threads;
  bo.gap_threshold_s = opt_.gap_threshold_s;
  d2e::media::BatchDecoder dec(bo);
  for (;;) {
    size_t b;
    {
      std::unique_lock lk(mu_);
      cv_.wait(lk, [&] {
        return stop_ || next_claim_ >= num_batches_ || next_claim_ < next_out_ + std::max<size_t>(1, opt_.prefetch);
      });
      if (stop_ || next_claim_ >= num_batches_) return;
      b = next_claim_++;
    }
    FrameBatch fb;
    std::string err;
    try {
      fb = load(b, &dec);
    } catch (const std::exception& e) {
      err = e.what();
    }
    {
      std::lock_guard lk(mu_);
      if (err.empty()) ready_.emplace(b, std::move(fb));
      else failed_.emplace(b, err);
    }
    cv_.notify_all();
  }
}

std::optional<FrameBatch> FrameLoader::next() {
  std::unique_lock lk(mu_);
  if (next_out_ >= num_batches_) return std::nullopt;
  size_t b = next_out_;
  cv_.wait(lk, [&] { return ready_.count(b) || failed_.count(b); });
  if (auto f = failed_.find(b); f != failed_.end()) {
    std::string e = f->second;
    stop_ = true;
    lk.unlock();
    cv_.notify_all();
    throw Error(e);
  }
  FrameBatch fb = std::move(ready_.at(b));
  ready_.erase(b);
  next_out_++;
  stats_.batches++;
  stats_.sequences += fb.sequences.size();
  stats_.frames += fb.num_frames();
  stats_.missing_frames += fb.missing_frames;
  lk.unlock();
  cv_.notify_all();
  return fb;
}

FrameLoaderStats FrameLoader::stats() const {
  std::lock_guard lk(mu_);
  return stats_;
}

}  // namespace d2e::data
