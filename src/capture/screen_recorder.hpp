// Screen capture (XShm, optional XFixes cursor) at a target frame rate, encoded with libavcodec and
// muxed into Matroska by libavformat, on two threads (grab+convert, encode+mux).
//
// Timestamps: each frame's pts is its grab time (CLOCK_MONOTONIC) minus the first frame's grab
// time, rounded to the container time base (Matroska: 1 ms) *before* encoding; the ScreenFrame
// event carries exactly that value in ns, so a lookup at pts_ns finds this frame. There are no
// B-frames, so packets keep the frame pts. A UTC subtitle track (S_TEXT/UTF8) holds, once a
// second, a cue at a frame's pts whose text is that frame's CLOCK_REALTIME ns (ocap's
// utctimestampsrc layout: "UTC at pts 0" = text - cue start).
//
// Drops are never silent: a grab that misses its slot counts the skipped slots, a full encoder
// queue counts the frame it could not queue; both are in stats().
//
// Crash safety: clusters are closed at least every second and the file is flushed after each
// packet, so after kill -9 the .mkv holds everything up to the last closed cluster and plays.
#pragma once

#include "capture/events.hpp"
#include "capture/types.hpp"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace d2e::capture {

struct CaptureTarget {
  enum class Kind { Screen, Monitor, Region, Window } kind = Kind::Screen;
  int monitor = 0;          // Kind::Monitor: index into list_monitors()
  Rect region;              // Kind::Region
  std::string window_name;  // Kind::Window: substring of the title; the capture follows the window
};

struct VideoOptions {
  std::string display;  // empty = $DISPLAY
  std::string path;     // output .mkv
  std::string uri;      // media_ref.uri written into ScreenFrame (default: path)
  CaptureTarget target;
  double fps = 60.0;
  bool show_cursor = true;
  std::string encoder = "auto";  // "auto" or an FFmpeg encoder name (libx264, libx265, h264_nvenc, ...)
  std::string preset;            // empty = a default that keeps up on a small CPU
  int crf = 23;                  // software encoders
  int gop = 30;                  // frames between keyframes (ocap: 30)
  int queue_frames = 6;          // grab buffers (XShm images) between grabber and encoder
  bool utc_subtitles = true;
  // Audio from a PulseAudio/PipeWire source (default: the default sink's monitor, i.e. what the
  // desktop plays), encoded with Opus into the same .mkv on the video's timeline. Without an
  // audio server the recording goes on without audio; audio_note() says why.
  bool audio = false;
  std::string audio_device = "@DEFAULT_MONITOR@";
  int audio_bitrate = 96000;
};

struct VideoStats {
  uint64_t frames_grabbed = 0;
  uint64_t frames_encoded = 0;  // packets written
  uint64_t dropped_late = 0;    // frame slots missed by the grabber
  uint64_t dropped_queue = 0;   // frame slots skipped because every grab buffer was queued (encoder behind)
  uint64_t bytes_written = 0;
  uint64_t audio_packets = 0;
  double elapsed_s = 0;
  uint64_t dropped() const { return dropped_late + dropped_queue; }
};

// Encoders tried by "auto", in order: hardware first, then software.
std::vector<std::string> auto_encoder_candidates();

class ScreenRecorder {
 public:
  // Opens the display, resolves the capture area, opens encoder and output (so errors show up
  // here, not later). Throws CaptureError.
  ScreenRecorder(EventQueue& queue, VideoOptions options);
  ~ScreenRecorder();
  ScreenRecorder(const ScreenRecorder&) = delete;
  ScreenRecorder& operator=(const ScreenRecorder&) = delete;

  void start();
  // Stops grabbing, encodes everything queued, writes the trailer. Idempotent.
  void stop();

  VideoStats stats() const;
  std::string encoder_name() const;
  bool has_audio() const;
  std::string audio_note() const;  // why there is no audio (empty when audio is recorded or not asked for)
  int width() const;               // encoded size
  int height() const;
  int source_width() const;  // captured area before even-size cropping
  int source_height() const;
  int64_t start_utc_ns() const;  // CLOCK_REALTIME at pts 0 (valid once the first frame is grabbed)
  // First error of the encoder/muxer thread (e.g. disk full); empty if none. After an error the
  // recorder stops by itself; what was written stays valid.
  std::string error() const;
  bool failed() const;
  // Kind::Window: the followed window was closed or unmapped, so grabbing stopped (no frame shows
  // other windows); target_lost_note() says when. The recording stays valid.
  bool target_lost() const;
  std::string target_lost_note() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace d2e::capture
