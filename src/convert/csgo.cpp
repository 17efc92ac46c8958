#include "convert/csgo.hpp"

#include "convert/errors.hpp"
#include "convert/hdf5_file.hpp"
#include "media/errors.hpp"
#include "owa/file_ops.hpp"
#include "owa/messages.hpp"
#include "owa/writer.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <set>

namespace fs = std::filesystem;

namespace d2e::convert {

std::string CsgoOptions::options_text() const {
  return fmt::format("fps={}/{};channels={};container={};codec={};keyint={};crf={};preset={};tune={}", fps_num, fps_den,
                     channels == ChannelOrder::BGR ? "bgr" : "rgb", container, video.codec, video.keyint, video.crf,
                     video.preset, video.tune);
}

CsgoAction decode_csgo_action(const double* v) {
  CsgoAction a;
  for (int k = 0; k < kCsgoKeys; ++k)
    if (v[k] > 0.5) a.keys.push_back(k);
  a.left = v[kCsgoKeys] > 0.5;
  a.right = v[kCsgoKeys + 1] > 0.5;
  const double* x = v + kCsgoKeys + 2;
  const double* y = x + kCsgoMouseX.size();
  size_t xi = std::max_element(x, x + kCsgoMouseX.size()) - x;  // first largest, like numpy's argmax
  size_t yi = std::max_element(y, y + kCsgoMouseY.size()) - y;
  if (x[xi] > 0.5) a.dx = kCsgoMouseX[xi];
  if (y[yi] > 0.5) a.dy = kCsgoMouseY[yi];
  return a;
}

std::vector<std::string> find_csgo_inputs(const std::vector<std::string>& inputs) {
  return find_inputs(inputs, {".hdf5", ".h5"});
}

std::string csgo_output(const std::string& hdf5, const BatchOptions& batch) {
  return (fs::path(batch.output_dir) / fs::path(hdf5).filename().replace_extension(".mcap")).string();
}

namespace {

// Indices i of the root's frame_i_x datasets.
std::vector<uint64_t> frame_indices(const hdf5::File& f) {
  std::vector<uint64_t> out;
  for (const auto& n : f.root_names()) {
    if (n.size() < 9 || n.rfind("frame_", 0) != 0 || n.compare(n.size() - 2, 2, "_x") != 0) continue;
    std::string num = n.substr(6, n.size() - 8);
    if (num.empty() || num.size() > 9 || num.find_first_not_of("0123456789") != std::string::npos) continue;
    if (num.size() > 1 && num[0] == '0') continue;
    out.push_back(std::stoull(num));
  }
  std::sort(out.begin(), out.end());
  return out;
}

int64_t frame_time(uint64_t i, const CsgoOptions& o) {
  return static_cast<int64_t>((static_cast<__int128>(i) * 1'000'000'000 * o.fps_den) / o.fps_num);
}

}  // namespace

EpisodeResult convert_csgo(const std::string& path, const BatchOptions& batch, const CsgoOptions& o) {
  EpisodeResult r;
  r.input = path;
  r.mcap = csgo_output(path, batch);
  if (o.container != "mkv" && o.container != "mp4")
    throw Error("video container '" + o.container + "': expected mkv or mp4");
  r.video = fs::path(r.mcap).replace_extension("." + o.container).string();
  const detail::SourceId source = detail::source_id(path);
  const std::string options = o.options_text();
  d2e::ensure_output_distinct(r.mcap, {path});  // outputs that are the input under another name
  d2e::ensure_output_distinct(r.video, {path}, "output video");
  if (!batch.overwrite && detail::up_to_date(r.mcap, "csgo", source, options, r)) return r;

  hdf5::File file(path);  // throws: missing, not HDF5, truncated
  const auto indices = frame_indices(file);
  if (indices.empty()) throw Error("no frame_<i>_x dataset: not a file of the CS:GO deathmatch dataset", path);
  uint64_t n = 0;
  while (n < indices.size() && indices[n] == n) ++n;
  if (n < indices.size())
    r.problems.push_back(
        fmt::format("{}: frame {}: dataset frame_{}_x is missing (the file has {} frame_<i>_x "
                    "datasets, up to frame_{}_x); frames {}.. are not converted",
                    path, n, n, indices.size(), indices.back(), n));
  if (n == 0) {
    r.status = Status::Failed;
    r.error = r.problems.front();
    return r;
  }

  if (auto parent = fs::path(r.mcap).parent_path(); !parent.empty()) fs::create_directories(parent);
  owa::TempFile tmp_video(detail::temp_path(r.video)), tmp_mcap(detail::temp_path(r.mcap));
  std::unique_ptr<media::VideoWriter> video;
  const std::string uri = detail::media_uri(r.mcap, r.video);
  std::vector<uint8_t> pixels;
  std::vector<double> action, helper;
  std::string kills, deaths;
  int width = 0, height = 0;
  {
    owa::Writer w(tmp_mcap.path());
    auto put = [&](std::string_view topic, int64_t t, const auto& msg) {
      w.write(topic, static_cast<uint64_t>(t), msg);
      r.messages[std::string(topic)]++;
    };
    std::vector<int> held_keys;  // key indices, in press order
    bool held_left = false, held_right = false;
    int64_t last_second = -1;
    uint64_t done = 0;
    for (uint64_t i = 0; i < n; ++i) {
      const std::string xname = fmt::format("frame_{}_x", i), yname = fmt::format("frame_{}_y", i);
      // read and check frame i; damage ends the conversion here
      try {
        hdf5::DatasetInfo xi = file.info(xname);
        if (xi.dims.size() != 3 || xi.dims[2] != 3)
          throw Error(fmt::format("{} has shape {}, expected (height, width, 3)", xname, xi.shape_text()));
        if (xi.element != hdf5::ElementClass::Integer || xi.element_size != 1 || xi.is_signed)
          throw Error(fmt::format("{} holds {}, expected uint8 pixels", xname, xi.type_text()));
        if (i == 0) {
          if (xi.dims[0] > 4096 || xi.dims[1] > 4096 || xi.dims[0] % 2 || xi.dims[1] % 2 || xi.dims[0] < 2 ||
              xi.dims[1] < 2)
            throw Error(fmt::format("{} has shape {}: width and height must be even (4:2:0 video) and at most 4096",
                                    xname, xi.shape_text()));
          height = static_cast<int>(xi.dims[0]);
          width = static_cast<int>(xi.dims[1]);
        } else if (xi.dims[0] != uint64_t(height) || xi.dims[1] != uint64_t(width)) {
          throw Error(
              fmt::format("{} has shape {}, but frame 0 is ({}, {}, 3)", xname, xi.shape_text(), height, width));
        }
        hdf5::DatasetInfo yi = file.info(yname);
        if (yi.dims.size() != 1 || yi.dims[0] != kCsgoActionSize)
          throw Error(
              fmt::format("{} has shape {}, expected ({},) (11 keys, 2 clicks, 23 mouse-x bins, 15 mouse-y bins)",
                          yname, yi.shape_text(), kCsgoActionSize));
        if (yi.element == hdf5::ElementClass::Other)
          throw Error(fmt::format("{} holds {}, expected numbers", yname, yi.type_text()));
        file.read_u8(xname, pixels);
        file.read_f64(yname, action);
      } catch (const Error& e) {
        r.problems.push_back(fmt::format("{}: frame {}: {}; frames {}..{} are not converted", path, i, e.reason(), i,
                                         indices.size() - 1));
        break;
      }
      if (i == 0) {
        media::VideoWriterOptions vo = o.video;
        vo.fps_num = o.fps_num;
        vo.fps_den = o.fps_den;
        vo.format = o.container == "mkv" ? "matroska" : "mp4";
        video = std::make_unique<media::VideoWriter>(
            tmp_video.path(), width, height,
            o.channels == ChannelOrder::BGR ? media::InputPixels::BGR24 : media::InputPixels::RGB24, vo);
      }
      const int64_t pts = video->write(pixels.data());
      const int64_t t = frame_time(i, o);
      if (t / 1'000'000'000 > last_second) {
        put("window", t, owa::WindowInfo{"Counter-Strike: Global Offensive", {0, 0, width, height}, 1});
        last_second = t / 1'000'000'000;
      }
      owa::ScreenCaptured sc;
      sc.utc_ns = t;
      sc.source_shape = owa::Shape{width, height};
      sc.shape = owa::Shape{width, height};
      sc.media_ref = owa::MediaRef{uri, pts};
      put("screen", t, sc);

      const CsgoAction a = decode_csgo_action(action.data());
      for (auto it = held_keys.begin(); it != held_keys.end();) {
        if (std::find(a.keys.begin(), a.keys.end(), *it) == a.keys.end()) {
          put("keyboard", t, owa::KeyboardEvent{owa::KeyEventType::Release, kCsgoKeyVk[*it], t});
          it = held_keys.erase(it);
        } else {
          ++it;
        }
      }
      for (int k : a.keys)
        if (std::find(held_keys.begin(), held_keys.end(), k) == held_keys.end()) {
          held_keys.push_back(k);
          put("keyboard", t, owa::KeyboardEvent{owa::KeyEventType::Press, kCsgoKeyVk[k], t});
        }
      using namespace owa::raw_mouse;
      auto button = [&](int64_t flag) { put("mouse/raw", t, owa::RawMouseEvent{0, 0, 0, flag, 0, std::nullopt, t}); };
      if (a.dx != 0 || a.dy != 0) put("mouse/raw", t, owa::RawMouseEvent{a.dx, a.dy, 0, 0, 0, std::nullopt, t});
      if (held_left && !a.left) button(kLeftUp);
      if (held_right && !a.right) button(kRightUp);
      if (!held_left && a.left) button(kLeftDown);
      if (!held_right && a.right) button(kRightDown);
      held_left = a.left, held_right = a.right;

      // [kill, death] flags, kept in the d2e_convert record (no desktop message carries them)
      const std::string hname = fmt::format("frame_{}_helperarr", i);
      if (file.exists(hname)) {
        try {
          hdf5::DatasetInfo hi = file.info(hname);
          if (hi.dims == std::vector<uint64_t>{2} && hi.element != hdf5::ElementClass::Other) {
            file.read_f64(hname, helper);
            if (helper[0] > 0.5) kills += (kills.empty() ? "" : ",") + std::to_string(i);
            if (helper[1] > 0.5) deaths += (deaths.empty() ? "" : ",") + std::to_string(i);
          }
        } catch (const Error&) {
          // auxiliary: unreadable flags are not worth stopping for
        }
      }
      ++done;
    }
    if (done == 0) {
      r.status = Status::Failed;
      r.error = r.problems.front();
      return r;
    }
    if (batch.strict && !r.problems.empty()) {
      r.status = Status::Failed;
      r.error = r.problems.front() + " (--strict)";
      return r;
    }
    video->finish();
    r.ticks = r.frames = done;
    r.status = r.problems.empty() ? Status::Complete : Status::Partial;
    auto rec = detail::record("csgo", source, options, r, uri, fs::file_size(tmp_video.path()));
    rec["hdf5_frames"] = std::to_string(indices.size());
    rec["width"] = std::to_string(width);
    rec["height"] = std::to_string(height);
    rec["kill_frames"] = kills;
    rec["death_frames"] = deaths;
    w.write_metadata("d2e_convert", rec);
    w.close();
  }
  detail::commit(tmp_video.path(), r.video);
  tmp_video.release();
  detail::commit(tmp_mcap.path(), r.mcap);
  tmp_mcap.release();
  return r;
}

BatchSummary convert_csgo_batch(const std::vector<std::string>& inputs, const BatchOptions& batch,
                                const CsgoOptions& options,
                                const std::function<void(const EpisodeResult&)>& on_episode) {
  auto files = find_csgo_inputs(inputs);
  return run_batch(
      "convert csgo", files, [&](const std::string& in) { return csgo_output(in, batch); }, batch,
      [&](const std::string& in) { return convert_csgo(in, batch, options); }, on_episode);
}

}  // namespace d2e::convert
