// owl video transcode IN OUT [--codec libx264|libx265] [--keyint 30] [--crf 23] [--fps F] [--width W] [--height H] ...
#include "command.hpp"

#include "media/errors.hpp"
#include "media/transcode.hpp"

#include <cstdio>
#include <memory>

static owl::Command transcode{
    "video", "transcode",
    "Re-encode a video for training: H.264 (or H.265), fixed keyframe interval, no B-frames, no scene cuts",
    [](CLI::App& app) {
      struct Args {
        std::string in, out;
        d2e::media::TranscodeOptions o;
        bool quiet = false;
      };
      auto a = std::make_shared<Args>();
      const CLI::Validator size_check(
          [](std::string& s) -> std::string {
            int v = 0;
            try {
              size_t used = 0;
              v = std::stoi(s, &used);
              if (used != s.size()) return "'" + s + "' is not a whole number";
            } catch (const std::exception&) {
              return "'" + s + "' is not a whole number";
            }
            if (v == 0 || v == -1 || (v > 0 && v % 2 == 0 && v <= 16384)) return "";
            return "'" + s + "': give an even size 2..16384 (4:2:0 video), 0 (keep) or -1 (keep aspect ratio)";
          },
          "SIZE");
      app.add_option("INPUT", a->in, "input video")->required();
      app.add_option("OUTPUT", a->out, "output video (container from the extension: .mkv, .mp4)")->required();
      app.add_option("-c,--codec", a->o.codec, "encoder: libx264 or libx265")
          ->capture_default_str()
          ->check(CLI::IsMember({"libx264", "libx265"}));
      app.add_option("-k,--keyint", a->o.keyint, "frames between keyframes")
          ->capture_default_str()
          ->check(CLI::Range(1, 100000));
      app.add_option("--crf", a->o.crf, "constant rate factor 0..51")->capture_default_str()->check(CLI::Range(0, 51));
      app.add_option("--preset", a->o.preset, "x264/x265 preset")->capture_default_str();
      app.add_option("--tune", a->o.tune, "x264/x265 tune, e.g. fastdecode (no CABAC, no deblocking: faster decoding)");
      app.add_option(
          "--params", a->o.codec_params,
          "extra x264-params/x265-params key=value:..., e.g. ref=1:no-deblock=1 (after the fixed keyint settings)");
      app.add_option("-f,--fps", a->o.fps, "output constant frame rate (default: keep input timestamps)")
          ->check(CLI::PositiveNumber);
      app.add_option("-W,--width", a->o.width, "output width (-1: keep aspect ratio from --height)")->check(size_check);
      app.add_option("-H,--height", a->o.height, "output height (-1: keep aspect ratio from --width)")
          ->check(size_check);
      app.add_flag("--keep-audio,!--drop-audio", a->o.keep_audio, "copy audio streams (default: drop)");
      app.add_flag("--keep-subtitles,!--drop-subtitles", a->o.keep_subtitles,
                   "copy subtitle streams, e.g. OCAP's UTC track (default: keep)");
      app.add_option("--threads", a->o.threads, "encoder threads (0 = automatic)")->capture_default_str();
      app.add_flag("-q,--quiet", a->quiet, "no progress bar");
      return owl::Run([a] {
        d2e::media::quiet_ffmpeg_logs();
        if (a->o.width == -1 && a->o.height == -1) throw owl::UsageError("--width and --height cannot both be -1");
        a->o.progress = !a->quiet;
        auto r = d2e::media::transcode(a->in, a->out, a->o);
        std::printf("Transcoded %s -> %s: %lld frames in, %lld frames out, %dx%d, %s keyint %d, CRF %d%s\n",
                    a->in.c_str(), a->out.c_str(), static_cast<long long>(r.frames_in),
                    static_cast<long long>(r.frames_out), r.width, r.height, a->o.codec.c_str(), a->o.keyint, a->o.crf,
                    a->o.fps > 0 ? (", " + std::to_string(a->o.fps) + " fps CFR").c_str() : "");
        return 0;
      });
    }};
