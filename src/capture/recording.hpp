// One recording session: input listener + screen recorder (video, audio) feeding one EventQueue,
// drained by a writer thread into an EventSink (polled every 100 ms, so an OwaMcapSink hands its
// data to the kernel at least once a second) and closed at the end.
// Stop order: inputs, video (encoder drained, trailer written), then the queue is drained and
// the end metadata written, so nothing read before stop() is lost.
#pragma once

#include "capture/events.hpp"
#include "capture/input_listener.hpp"
#include "capture/screen_recorder.hpp"

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace d2e::capture {

struct RecordingOptions {
  std::string display;  // empty = $DISPLAY
  bool video = true;
  bool audio = true;
  VideoOptions video_options;  // path/uri/target/fps/cursor/encoder; display is filled in
  InputOptions input_options;
};

struct RecordingStatus {
  double elapsed_s = 0;
  double fps = 0;  // encoded frames / elapsed
  uint64_t frames = 0;
  uint64_t dropped = 0;
  uint64_t events = 0;  // events written to the sink
  uint64_t bytes = 0;   // video + events
  bool failed = false;
  std::string error;
  // --window-name: the window is gone and the video stopped (a clean end, not a failure).
  bool target_lost = false;
  std::string target_note;
};

class Recording {
 public:
  // Opens everything (display, encoder, output) so that setup errors are thrown here.
  Recording(RecordingOptions options, std::unique_ptr<EventSink> sink);
  ~Recording();
  void start();
  void stop();  // idempotent; flushes and closes everything
  RecordingStatus status() const;
  // Notes for the user, each once (e.g. "no audio server: recording without audio").
  std::vector<std::string> take_notes();
  const ScreenRecorder* video() const { return video_.get(); }

 private:
  void writer_loop();
  void note(std::string s);
  RecordingOptions opt_;
  std::unique_ptr<EventSink> sink_;
  EventQueue queue_;
  std::unique_ptr<InputListener> input_;
  std::unique_ptr<ScreenRecorder> video_;
  std::thread writer_;
  std::atomic<bool> running_{false}, writer_stop_{false};
  std::atomic<uint64_t> written_{0};
  std::atomic<int64_t> start_mono_{0}, stop_mono_{0};
  mutable std::mutex mu_;
  std::vector<std::string> notes_;
  std::string error_;
};

}  // namespace d2e::capture
