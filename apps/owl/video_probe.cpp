// owl video probe FILE [--json] [--frames]
#include "command.hpp"

#include "media/errors.hpp"
#include "media/probe.hpp"

#include <cstdio>
#include <memory>

static owl::Group video_group{"video", "Probe, transcode and decode videos"};

static owl::Command probe{"video", "probe",
                          "Show container, codec, frame rate (CFR/VFR), I/P/B counts and keyframe intervals",
                          [](CLI::App& app) {
                            auto path = std::make_shared<std::string>();
                            auto json = std::make_shared<bool>(false);
                            auto frames = std::make_shared<bool>(false);
                            app.add_option("FILE", *path, "video file")->required();
                            app.add_flag("--json", *json, "print JSON instead of text");
                            app.add_flag("--frames", *frames, "with --json: include every frame (pts, type, size)");
                            return owl::Run([path, json, frames] {
                              d2e::media::quiet_ffmpeg_logs();
                              auto p = d2e::media::probe_video(*path);
                              std::string out = *json ? d2e::media::to_json(p, *frames) + "\n" : d2e::media::to_text(p);
                              std::fputs(out.c_str(), stdout);
                              return 0;
                            });
                          }};
