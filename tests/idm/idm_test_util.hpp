// Helpers for the idm tests: temporary folders, small OWAMcap files, a vocabulary file.
#pragma once

#include "data/factorized.hpp"
#include "owa/writer.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

namespace idm_test {
using namespace d2e;

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    auto base = std::filesystem::temp_directory_path() /
                ("d2e_idm_" + std::to_string(::getpid()) + "_" + std::to_string(counter()++));
    std::filesystem::remove_all(base);
    std::filesystem::create_directories(base);
    path = base;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
  static int& counter() {
    static int c = 0;
    return c;
  }
};

constexpr int64_t ms = 1'000'000;

// A tiny OWAMcap writer for the evaluation tests.
struct McapBuilder {
  owa::Writer w;
  explicit McapBuilder(const std::string& path) : w(path) {}
  void screen(int64_t log, int64_t pts, const std::string& uri = "video.mkv") {
    owa::ScreenCaptured s;
    s.utc_ns = log;
    s.media_ref = owa::MediaRef{uri, pts};
    w.write("screen", static_cast<uint64_t>(log), s);
  }
  void key(int64_t log, bool press, int vk) {
    w.write("keyboard", static_cast<uint64_t>(log),
            owa::KeyboardEvent{press ? owa::KeyEventType::Press : owa::KeyEventType::Release, vk, {}});
  }
  void mouse(int64_t log, int64_t dx, int64_t dy, int64_t flags = 0, int64_t data = 0) {
    owa::RawMouseEvent r;
    r.last_x = dx, r.last_y = dy, r.button_flags = flags, r.button_data = data;
    w.write("mouse/raw", static_cast<uint64_t>(log), r);
  }
};

// A vocabulary file for the factorized encoder with InternVL3 image tokens.
inline std::string write_vocab(const TempDir& dir) {
  auto path = dir.file("vocab.json");
  data::FactorizedEncoder enc;
  std::ofstream(path) << enc.make_vocabulary().to_json().dump();
  return path;
}

// A small test video made with ffmpeg's testsrc2 (cached in the build folder).
inline std::string test_video(const std::string& name, double seconds, int fps, const std::string& opts) {
  std::string d = D2E_BINARY_DIR "/tests/idm/videos";
  std::filesystem::create_directories(d);
  std::string path = d + "/" + name;
  if (!std::filesystem::exists(path)) {
    std::string tmp = path + ".tmp." + std::to_string(::getpid()) + std::filesystem::path(path).extension().string();
    std::string cmd = "ffmpeg -nostdin -v error -y -f lavfi -i 'testsrc2=size=160x90:rate=" + std::to_string(fps) +
                      ":duration=" + std::to_string(seconds) + "' " + opts + " '" + tmp + "'";
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("failed: " + cmd);
    std::filesystem::rename(tmp, path);
  }
  return path;
}

// The 3 s, 30 fps H.264 test pattern most labeling tests read (made once per build).
inline std::string pattern_video() {
  return test_video("pattern_3s_30fps.mkv", 3, 30, "-c:v libx264 -preset veryfast -pix_fmt yuv420p");
}

}  // namespace idm_test
