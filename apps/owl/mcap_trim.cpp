// owl mcap trim INPUT OUTPUT (--video-start S --video-end E | --mcap-start S --mcap-end E)
#include "command.hpp"

#include "owa/trim.hpp"

#include <cstdio>

using namespace d2e;

static owl::Command trim{
    "mcap", "trim", "Cut a recording (.mcap and its video) to a time range; needs ffmpeg", [](CLI::App& app) {
      struct Args {
        std::string input, output;
        double vs = -1, ve = -1, ms = -1, me = -1, max_margin = 5.0;
      };
      auto a = std::make_shared<Args>();
      app.add_option("INPUT", a->input, "OWAMcap file")->required();
      app.add_option("OUTPUT", a->output, "output .mcap (the video goes next to it, as OUTPUT.mkv)")->required();
      auto* vs = app.add_option("--video-start", a->vs, "start, seconds of video time")->check(CLI::NonNegativeNumber);
      auto* ve = app.add_option("--video-end", a->ve, "end, seconds of video time")->check(CLI::NonNegativeNumber);
      auto* ms = app.add_option("--mcap-start", a->ms, "start, seconds after the first message")
                     ->check(CLI::NonNegativeNumber);
      auto* me =
          app.add_option("--mcap-end", a->me, "end, seconds after the first message")->check(CLI::NonNegativeNumber);
      vs->excludes(ms)->excludes(me);
      ve->excludes(ms)->excludes(me);
      app.add_option("--max-margin", a->max_margin, "refuse more than this many seconds of extra video content")
          ->check(CLI::NonNegativeNumber);
      return owl::Run([a] {
        owa::TrimOptions o;
        if (a->vs >= 0 || a->ve >= 0) {
          if (a->vs < 0 || a->ve < 0) throw owl::UsageError("--video-start and --video-end go together");
          o.video_start = a->vs;
          o.video_end = a->ve;
        } else if (a->ms >= 0 || a->me >= 0) {
          if (a->ms < 0 || a->me < 0) throw owl::UsageError("--mcap-start and --mcap-end go together");
          o.mcap_start = a->ms;
          o.mcap_end = a->me;
        } else {
          throw owl::UsageError("give --video-start/--video-end or --mcap-start/--mcap-end");
        }
        double s = o.video_start ? *o.video_start : *o.mcap_start, e = o.video_end ? *o.video_end : *o.mcap_end;
        if (e <= s) throw owl::UsageError("the end must be after the start");
        o.max_margin = a->max_margin;
        std::printf("Input: %s\nTrim range: [%.3f, %.3f] (%s time, max-margin: %.1f)\n", a->input.c_str(), s, e,
                    o.video_start ? "video" : "mcap", o.max_margin);
        auto r = owa::trim(a->input, a->output, o);
        std::printf("Video margin: before=%.3f s, after=%.3f s (UTC from %s)\n", r.extra_before, r.extra_after,
                    r.utc_from_subtitles ? "the video's subtitle track" : "the screen messages");
        std::printf("Output:\n  %s -> %s (%llu messages, %llu screen frames)\n  %s -> %s\n", a->input.c_str(),
                    r.output_mcap.c_str(), static_cast<unsigned long long>(r.messages),
                    static_cast<unsigned long long>(r.screen_messages), r.input_video.c_str(), r.output_video.c_str());
        return 0;
      });
    }};
