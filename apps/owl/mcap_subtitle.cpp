// owl mcap subtitle FILE: SRT or ASS subtitles showing keyboard and mouse activity.
#include "command.hpp"

#include "owa/summary.hpp"
#include "owa/tools.hpp"
#include "util/same_file.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace d2e;

static owl::Command subtitle{
    "mcap", "subtitle", "Write SRT or ASS subtitles of keyboard and mouse activity, to watch with the .mkv",
    [](CLI::App& app) {
      struct Args {
        std::string input, output, format;
        int width = 1920, height = 1080;
      };
      auto a = std::make_shared<Args>();
      app.add_option("INPUT", a->input, "OWAMcap file")->required();
      app.add_option("-o,--output", a->output, "output file (default: INPUT with .ass or .srt)");
      app.add_option("-f,--format", a->format, "srt or ass (default: from --output's extension, else ass)")
          ->check(CLI::IsMember({"srt", "ass"}));
      app.add_option("--width", a->width, "video width (ASS play resolution, cursor bounds)")
          ->check(CLI::PositiveNumber);
      app.add_option("--height", a->height, "video height")->check(CLI::PositiveNumber);
      return owl::Run([a] {
        namespace fs = std::filesystem;
        std::string fmt = a->format;
        if (fmt.empty() && !a->output.empty()) {
          auto ext = fs::path(a->output).extension().string();
          if (ext == ".srt") fmt = "srt";
          else if (ext == ".ass") fmt = "ass";
        }
        if (fmt.empty()) fmt = "ass";
        std::string out = a->output.empty() ? fs::path(a->input).replace_extension("." + fmt).string() : a->output;
        // Never over the recording or a video it references (or a temporary file's target).
        std::vector<fs::path> inputs{a->input, fs::path(a->input).replace_extension(".mkv")};
        for (const auto& v : owa::summarize(a->input).videos) inputs.push_back(v.resolved_path);
        d2e::ensure_output_distinct(out, inputs, "output");
        d2e::ensure_output_distinct(out + ".tmp", inputs, "temporary output");
        owa::SubtitleOptions o;
        o.format = fmt == "srt" ? owa::SubtitleFormat::Srt : owa::SubtitleFormat::Ass;
        o.width = a->width;
        o.height = a->height;
        auto r = owa::make_subtitles(a->input, o);
        std::string tmp = out + ".tmp";
        {
          std::ofstream f(tmp, std::ios::binary);
          f << r.text;
          f.close();
          if (!f) {
            std::error_code ec;
            fs::remove(tmp, ec);
            throw std::runtime_error("cannot write " + tmp);
          }
        }
        std::error_code ec;
        fs::rename(tmp, out, ec);
        if (ec) {
          std::error_code ec2;
          fs::remove(tmp, ec2);
          throw std::runtime_error("cannot write " + out + ": " + ec.message());
        }
        std::printf("Subtitle saved: %s (%llu key presses, %llu clicks)\n", out.c_str(),
                    static_cast<unsigned long long>(r.key_presses), static_cast<unsigned long long>(r.clicks));
        if (o.format == owa::SubtitleFormat::Ass)
          std::printf("Play with: mpv %s --sub-file=%s\n",
                      fs::path(a->input).replace_extension(".mkv").string().c_str(), out.c_str());
        return 0;
      });
    }};
