// owl video vfr-to-cfr PATH [-o OUT] [--fps F]: convert variable-frame-rate videos to constant frame rate.
#include "command.hpp"

#include "media/errors.hpp"
#include "media/probe.hpp"
#include "media/transcode.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

namespace fs = std::filesystem;

static owl::Command vfr_to_cfr{
    "video", "vfr-to-cfr",
    "Convert variable frame rate videos (a file, or every .mkv under a folder) to constant frame rate, in place",
    [](CLI::App& app) {
      struct Args {
        std::string path, output;
        double fps = 0;
        int keyint = 30, crf = 23;
        bool dry_run = false, quiet = false;
      };
      auto a = std::make_shared<Args>();
      app.add_option("PATH", a->path, "video file, or a folder searched recursively for .mkv files")->required();
      app.add_option("-o,--output", a->output, "write here instead of replacing the file (single file only)");
      app.add_option("-f,--fps", a->fps, "output frame rate (default: the container's nominal rate, else 60)")
          ->check(CLI::PositiveNumber);
      app.add_option("-k,--keyint", a->keyint, "frames between keyframes")
          ->capture_default_str()
          ->check(CLI::Range(1, 100000));
      app.add_option("--crf", a->crf, "constant rate factor 0..51")->capture_default_str()->check(CLI::Range(0, 51));
      app.add_flag("--dry-run", a->dry_run, "only report which files would be converted");
      app.add_flag("-q,--quiet", a->quiet, "no progress bar");
      return owl::Run([a] {
        d2e::media::quiet_ffmpeg_logs();
        std::vector<fs::path> files;
        if (fs::is_directory(a->path)) {
          if (!a->output.empty()) throw owl::UsageError("--output needs a single input file");
          for (auto& e : fs::recursive_directory_iterator(a->path))
            if (e.is_regular_file() && e.path().extension() == ".mkv") files.push_back(e.path());
          std::sort(files.begin(), files.end());
        } else if (fs::exists(a->path)) {
          files.push_back(a->path);
        } else {
          throw std::runtime_error("'" + a->path + "': no such file or folder");
        }
        int failures = 0;
        for (const auto& f : files) {
          try {
            auto p = d2e::media::probe_video(f.string());
            if (p.constant_frame_rate && p.nominal_fps > 0 &&
                std::fabs(p.average_fps - p.nominal_fps) < 0.01 * p.nominal_fps) {
              std::printf("'%s' is already using CFR (%.3f fps). No conversion needed.\n", f.c_str(), p.average_fps);
              if (!a->output.empty()) throw std::runtime_error("'" + f.string() + "' is already CFR; nothing written");
              continue;
            }
            double fps = a->fps > 0 ? a->fps : (p.nominal_fps > 0 && p.nominal_fps <= 240 ? p.nominal_fps : 60.0);
            if (a->dry_run) {
              std::printf("[DRY RUN] would convert '%s' (%.2f fps average, VFR) to %.3f fps CFR\n", f.c_str(),
                          p.average_fps, fps);
              continue;
            }
            d2e::media::TranscodeOptions o;
            o.fps = fps;
            o.keyint = a->keyint;
            o.crf = a->crf;
            o.keep_audio = true;
            o.keep_subtitles = true;
            o.progress = !a->quiet;
            fs::path out = a->output.empty() ? fs::path(f.string() + ".cfr-tmp" + f.extension().string())
                                             : fs::path(a->output);
            auto r = d2e::media::transcode(f.string(), out.string(), o);
            if (a->output.empty()) fs::rename(out, f);
            std::printf("Successfully converted '%s' to CFR (%.3f fps, %lld frames)%s\n", f.c_str(), fps,
                        static_cast<long long>(r.frames_out), a->output.empty() ? "" : (" -> " + a->output).c_str());
          } catch (const std::exception& e) {
            if (files.size() == 1) throw;
            std::fprintf(stderr, "owl: %s\n", e.what());
            ++failures;
          }
        }
        return failures ? 1 : 0;
      });
    }};
