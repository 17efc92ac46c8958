// Re-encoding videos for training: H.264 (libx264) or H.265 (libx265) with a fixed keyframe
// interval, no B-frames and no scene-cut keyframes, so that any frame is at most keyint-1
// frames from the keyframe before it and decoding order equals presentation order.
//
//   d2e::media::TranscodeOptions o;      // libx264, keyint 30, CRF 23, keep timestamps
//   o.fps = 20; o.width = 640; o.height = -1;   // optional CFR conversion and scaling
//   d2e::media::transcode("in.mkv", "out.mkv", o);
//
// Timestamps: without fps the input presentation times are kept (made strictly increasing);
// with fps the output is constant frame rate, starting at the first input frame's time, each
// output slot showing the last input frame at or before it (frames duplicated or dropped).
#pragma once

#include <cstdint>
#include <string>

namespace d2e::media {

struct TranscodeOptions {
  std::string codec = "libx264";  // "libx264" or "libx265"
  int keyint = 30;                // frames between keyframes (fixed)
  int crf = 23;                   // 0..51
  std::string preset = "medium";  // x264/x265 preset
  std::string tune;               // x264/x265 tune, e.g. "fastdecode" (no CABAC, no deblocking); "" = none
  std::string codec_params;       // extra x264-params / x265-params "key=value:key=value", e.g. "ref=1:no-deblock=1";
                                  // appended after the fixed keyint/bframes/scenecut settings (libx264 only
                                  // warns about unknown keys: check the output, e.g. its x264 SEI)
  double fps = 0;                 // 0 = keep input timestamps (VFR stays VFR)
  int width = 0, height = 0;      // 0 = keep; -1 = derive from the other keeping aspect ratio
  bool keep_audio = false;        // copy audio streams unchanged
  bool keep_subtitles = true;     // copy subtitle streams (OCAP's UTC track) if the container can hold them
  int threads = 0;                // encoder threads, 0 = automatic
  bool progress = true;           // progress bar on stderr
};

struct TranscodeResult {
  int64_t frames_in = 0;
  int64_t frames_out = 0;
  int width = 0, height = 0;
};

// Throws MediaError (naming the input or output file) on failure; a partial output is removed.
TranscodeResult transcode(const std::string& input, const std::string& output, const TranscodeOptions& options = {});

}  // namespace d2e::media
