#include "capture/recording.hpp"

#include "capture/x11.hpp"
#include "owa/messages.hpp"

namespace d2e::capture {

Recording::Recording(RecordingOptions options, std::unique_ptr<EventSink> sink)
    : opt_(std::move(options)), sink_(std::move(sink)) {
  opt_.input_options.display = opt_.display;
  input_ = std::make_unique<InputListener>(queue_, opt_.input_options);
  if (opt_.video) {
    opt_.video_options.display = opt_.display;
    opt_.video_options.audio = opt_.audio;
    video_ = std::make_unique<ScreenRecorder>(queue_, opt_.video_options);
    if (!video_->audio_note().empty()) note(video_->audio_note());
  } else if (opt_.audio) {
    note("--no-video: audio is stored in the video file, so no audio either");
  }
  const auto rt = input_->repeat_timing();
  // The reference's records (Windows SPI values derived from the X server's settings) ...
  owa::KeyboardRepeatTiming krt;
  krt.keyboard_delay = rt.keyboard_delay;
  krt.keyboard_speed = rt.keyboard_speed;
  queue_.push_metadata(std::string(owa::KeyboardRepeatTiming::kMetadataName), krt.to_metadata());
  const auto pc = input_->pointer_control();
  // X acceleration (factor numerator/denominator past `threshold` pixels) in Windows terms:
  // MouseSpeed 1 ("enhance pointer precision") when the factor is above 1, MouseThreshold1 = the
  // X threshold; sensitivity and curves stay at the Windows defaults.
  owa::PointerBallisticsConfig pbc;
  pbc.mouse_speed = (pc.accel_denominator > 0 && pc.accel_numerator > pc.accel_denominator) ? 1 : 0;
  if (pc.threshold > 0) pbc.mouse_threshold1 = pc.threshold;
  queue_.push_metadata(std::string(owa::PointerBallisticsConfig::kMetadataName), pbc.to_metadata());
  // ... and the X server's own numbers.
  queue_.push_metadata("x11_keyboard_repeat", {{"delay_ms", std::to_string(rt.delay_ms)},
                                               {"interval_ms", std::to_string(rt.interval_ms)},
                                               {"auto_repeat", rt.enabled ? "on" : "off"},
                                               {"recorded_events", "transitions only (no repeat presses)"}});
  queue_.push_metadata("x11_pointer_control", {{"accel_numerator", std::to_string(pc.accel_numerator)},
                                               {"accel_denominator", std::to_string(pc.accel_denominator)},
                                               {"threshold", std::to_string(pc.threshold)}});
}

Recording::~Recording() { stop(); }

void Recording::note(std::string s) {
  std::lock_guard lk(mu_);
  notes_.push_back(std::move(s));
}

std::vector<std::string> Recording::take_notes() {
  std::lock_guard lk(mu_);
  auto n = std::move(notes_);
  notes_.clear();
  return n;
}

void Recording::start() {
  if (running_.exchange(true)) return;
  start_mono_ = monotonic_ns();
  writer_ = std::thread([this] { writer_loop(); });
  input_->start();
  if (video_) video_->start();
}

void Recording::writer_loop() {
  auto write_pending = [&] {
    for (auto& [name, values] : queue_.drain_metadata()) sink_->write_metadata(name, values);
    for (auto& e : queue_.drain(100)) {
      sink_->write(e);
      ++written_;
    }
  };
  try {
    while (!writer_stop_) {
      write_pending();
      sink_->poll();
    }
    write_pending();
    sink_->flush();
    sink_->close();
  } catch (const std::exception& e) {
    std::lock_guard lk(mu_);
    if (error_.empty()) error_ = std::string("writing events: ") + e.what();
  }
}

void Recording::stop() {
  if (!running_.exchange(false)) return;
  input_->stop();
  if (video_) {
    video_->stop();
    const auto s = video_->stats();
    queue_.push_metadata(
        "video_stats",
        {{"path", opt_.video_options.path},
         {"encoder", video_->encoder_name()},
         {"width", std::to_string(video_->width())},
         {"height", std::to_string(video_->height())},
         {"source_width", std::to_string(video_->source_width())},
         {"source_height", std::to_string(video_->source_height())},
         {"target_fps", std::to_string(opt_.video_options.fps)},
         {"frames_grabbed", std::to_string(s.frames_grabbed)},
         {"frames_encoded", std::to_string(s.frames_encoded)},
         {"dropped_frames", std::to_string(s.dropped())},
         {"dropped_late", std::to_string(s.dropped_late)},
         {"dropped_queue", std::to_string(s.dropped_queue)},
         {"video_start_utc_ns", std::to_string(video_->start_utc_ns())},
         {"audio", video_->has_audio() ? "opus 48000 Hz stereo, " + std::to_string(s.audio_packets) + " packets"
                                       : (video_->audio_note().empty() ? "off" : video_->audio_note())},
         {"error", video_->error()},
         {"capture_target", opt_.video_options.target.kind == CaptureTarget::Kind::Window
                                ? "window '" + opt_.video_options.target.window_name + "'"
                                : "screen area"},
         // what happened when a followed window went away: "" (it did not), else "stopped: ..."
         {"target_lost", video_->target_lost() ? "stopped: " + video_->target_lost_note() : ""}});
  }
  stop_mono_ = monotonic_ns();
  writer_stop_ = true;
  if (writer_.joinable()) writer_.join();
}

RecordingStatus Recording::status() const {
  RecordingStatus st;
  const int64_t end = stop_mono_ != 0 ? stop_mono_.load() : monotonic_ns();
  if (start_mono_ != 0) st.elapsed_s = static_cast<double>(end - start_mono_) / 1e9;
  st.events = written_;
  st.bytes = sink_->bytes_written();
  if (video_) {
    const auto v = video_->stats();
    st.frames = v.frames_encoded;
    st.dropped = v.dropped();
    st.bytes += v.bytes_written;
    if (v.elapsed_s > 0) st.fps = static_cast<double>(v.frames_grabbed) / v.elapsed_s;
    if (video_->failed()) {
      st.failed = true;
      st.error = video_->error();
    }
    if (video_->target_lost()) {
      st.target_lost = true;
      st.target_note = video_->target_lost_note();
    }
  }
  if (input_->display_lost() && !st.failed) {
    st.failed = true;
    st.error = "lost the connection to the X display (server gone)";
  }
  std::lock_guard lk(mu_);
  if (!error_.empty()) {
    st.failed = true;
    st.error = error_;
  }
  return st;
}

}  // namespace d2e::capture
