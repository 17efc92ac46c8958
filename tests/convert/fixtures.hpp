// Fixture episodes in the published formats of the two datasets, made by the tests (the real
// datasets cannot be downloaded here):
//
// - VPT: NAME.mp4 (ffmpeg testsrc2, 640x360, 20 fps, x264 with B-frames like a phone-grade
//   encoder) and NAME.jsonl with one line per tick holding every field of the v7.x action format
//   of the VPT README (mouse x/y/dx/dy/scaledX/scaledY/dwheel/buttons/newButtons, keyboard
//   keys/newKeys/chars, isGuiOpen, isGuiInventory, hotbar, yaw, pitch, xpos/ypos/zpos, tick, milli,
//   inventory, serverTick, serverTickDurationMs, stats).
// - CS:GO: hdf5_NAME.hdf5 written with libhdf5 as h5py writes dm_pretrain_process.py's output:
//   contiguous datasets frame_i_x (uint8 150x280x3, BGR), frame_i_xaux (float64 54),
//   frame_i_y (float64 51: keys, clicks, one-hot mouse bins), frame_i_helperarr (float64 2).
#pragma once

#include "convert/csgo.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <hdf5.h>
#include <random>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

namespace d2e::convert_test {

// Batch options for a test: outputs into `out`, no progress bar.
inline convert::BatchOptions batch(const std::string& out) {
  convert::BatchOptions b;
  b.output_dir = out;
  b.progress = false;
  return b;
}

inline std::string dir(const std::string& name) {
  std::string d = std::string(D2E_BINARY_DIR) + "/tests/convert/" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

inline void run(const std::string& cmd) {
  if (std::system(cmd.c_str()) != 0) throw std::runtime_error("failed: " + cmd);
}

// ------------------------------------------------------------------------------------ VPT
struct VptFixtureTick {
  std::vector<std::string> keys;
  std::vector<int> buttons, new_buttons;
  double dx = 0, dy = 0;
  bool gui = false;
  int hotbar = 0;
  int64_t milli = 0;
};

// A scripted player: keys held for a few ticks (mapped and unmapped names), buttons, fractional
// and .5 mouse deltas, a GUI stretch, hotbar changes, 50 ms wall-clock ticks with jitter.
inline std::vector<VptFixtureTick> vpt_script(int ticks, unsigned seed = 7) {
  std::mt19937 rng(seed);
  const std::vector<std::string> pool = {"key.keyboard.w",
                                         "key.keyboard.a",
                                         "key.keyboard.s",
                                         "key.keyboard.d",
                                         "key.keyboard.space",
                                         "key.keyboard.left.shift",
                                         "key.keyboard.left.control",
                                         "key.keyboard.e",
                                         "key.keyboard.2",
                                         "key.keyboard.f3",
                                         "key.keyboard.t",
                                         "key.keyboard.left.alt"};
  const double deltas[] = {0, 0, 0, 1, -1, 2.5, -2.5, 3.5, 0.5, -0.5, 1.25, -7.75, 40, -120};
  std::vector<VptFixtureTick> out;
  std::vector<std::string> held;
  std::vector<int> buttons;
  int hotbar = 2;
  int64_t milli = 1649575088006;
  for (int i = 0; i < ticks; ++i) {
    VptFixtureTick t;
    if (rng() % 4 == 0) {
      held.clear();
      for (const auto& k : pool)
        if (rng() % 5 == 0) held.push_back(k);
    }
    t.keys = held;
    std::vector<int> before = buttons;
    if (rng() % 5 == 0) {
      buttons.clear();
      unsigned r = rng() % 4;
      if (r == 1) buttons = {0};
      if (r == 2) buttons = {1};
      if (r == 3) buttons = {0, 2};
    }
    t.buttons = buttons;
    for (int b : buttons)
      if (std::find(before.begin(), before.end(), b) == before.end()) t.new_buttons.push_back(b);
    t.dx = deltas[rng() % std::size(deltas)];
    t.dy = deltas[rng() % std::size(deltas)];
    t.gui = i >= ticks / 2 && i < ticks / 2 + 10;
    if (rng() % 17 == 0) hotbar = int(rng() % 9);
    t.hotbar = hotbar;
    milli += 50 + int(rng() % 3) - 1;
    t.milli = milli;
    out.push_back(std::move(t));
  }
  return out;
}

inline std::string vpt_line(const VptFixtureTick& t, int index) {
  using nlohmann::json;
  json j = {
      {"mouse",
       {{"x", 640.0},
        {"y", 360.0},
        {"dx", t.dx},
        {"dy", t.dy},
        {"scaledX", t.dx - 366.0},
        {"scaledY", t.dy - 22.0},
        {"dwheel", 0.0},
        {"buttons", t.buttons},
        {"newButtons", t.new_buttons}}},
      {"keyboard", {{"keys", t.keys}, {"newKeys", json::array()}, {"chars", ""}}},
      {"isGuiOpen", t.gui},
      {"isGuiInventory", t.gui},
      {"hotbar", t.hotbar},
      {"yaw", -112.35006},
      {"pitch", 8.099996},
      {"xpos", 841.364694513396},
      {"ypos", 63.0},
      {"zpos", 24.956354839537802},
      {"tick", index},
      {"milli", t.milli},
      {"inventory", json::array({{{"type", "oak_door"}, {"quantity", 3}}, {{"type", "oak_planks"}, {"quantity", 59}}})},
      {"serverTick", 6001 + index},
      {"serverTickDurationMs", 36.3466},
      {"stats", {{"minecraft.custom:minecraft.jump", 4}, {"minecraft.custom:minecraft.walk_one_cm", 7554}}},
  };
  return j.dump();
}

inline void write_vpt_jsonl(const std::string& path, const std::vector<VptFixtureTick>& ticks) {
  if (auto parent = std::filesystem::path(path).parent_path(); !parent.empty())
    std::filesystem::create_directories(parent);
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  for (size_t i = 0; i < ticks.size(); ++i) f << vpt_line(ticks[i], int(i)) << "\n";
}

// 640x360 20 fps mp4 of `frames` frames (cached by frame count; copied to `path`).
inline void write_vpt_video(const std::string& path, int frames, const std::string& extra = "") {
  std::string cache = std::string(D2E_BINARY_DIR) + "/tests/convert/vpt_video_" + std::to_string(frames) +
                      (extra.empty() ? "" : "_faststart") + ".mp4";
  if (!std::filesystem::exists(cache)) {
    std::string tmp = cache + ".tmp" + std::to_string(::getpid()) + ".mp4";
    run("ffmpeg -nostdin -v error -y -f lavfi -i testsrc2=size=640x360:rate=20 -frames:v " + std::to_string(frames) +
        " -c:v libx264 -preset ultrafast -bf 2 -pix_fmt yuv420p " + extra + " '" + tmp + "'");
    std::filesystem::rename(tmp, cache);
  }
  if (auto parent = std::filesystem::path(path).parent_path(); !parent.empty())
    std::filesystem::create_directories(parent);
  std::filesystem::copy_file(cache, path, std::filesystem::copy_options::overwrite_existing);
}

// A VPT episode NAME.{mp4,jsonl} in `folder`; returns the .jsonl path.
inline std::string vpt_episode(const std::string& folder, const std::string& name,
                               const std::vector<VptFixtureTick>& ticks, int frames = -1) {
  std::string base = folder + "/" + name;
  write_vpt_video(base + ".mp4", frames < 0 ? int(ticks.size()) : frames);
  write_vpt_jsonl(base + ".jsonl", ticks);
  return base + ".jsonl";
}

// ------------------------------------------------------------------------------------ CS:GO
struct CsgoFixtureFrame {
  std::vector<int> keys;  // indices 0..10
  bool left = false, right = false;
  int xbin = 11, ybin = 7;  // indices into the bin tables (11 / 7: no movement)
  bool kill = false, death = false;
};

inline std::vector<CsgoFixtureFrame> csgo_script(int frames, unsigned seed = 3) {
  std::mt19937 rng(seed);
  std::vector<CsgoFixtureFrame> out;
  std::vector<int> keys;
  bool left = false, right = false;
  for (int i = 0; i < frames; ++i) {
    CsgoFixtureFrame f;
    if (rng() % 3 == 0) {
      keys.clear();
      for (int k = 0; k < convert::kCsgoKeys; ++k)
        if (rng() % 4 == 0) keys.push_back(k);
    }
    if (rng() % 4 == 0) left = !left;
    if (rng() % 9 == 0) right = !right;
    f.keys = keys;
    f.left = left, f.right = right;
    f.xbin = rng() % 2 ? 11 : int(rng() % convert::kCsgoMouseX.size());
    f.ybin = rng() % 2 ? 7 : int(rng() % convert::kCsgoMouseY.size());
    f.kill = rng() % 40 == 0;
    f.death = !f.kill && rng() % 60 == 0;
    out.push_back(f);
  }
  return out;
}

inline std::vector<double> csgo_vector(const CsgoFixtureFrame& f) {
  std::vector<double> y(convert::kCsgoActionSize, 0.0);
  for (int k : f.keys) y[k] = 1;
  y[11] = f.left, y[12] = f.right;
  y[13 + f.xbin] = 1;
  y[36 + f.ybin] = 1;
  return y;
}

// Frame i's pixels (B, G, R): a colour that moves with i, and a bright bar whose place moves too.
inline std::vector<uint8_t> csgo_pixels(int i, int h = 150, int w = 280) {
  std::vector<uint8_t> p(size_t(h) * w * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t* px = &p[(size_t(y) * w + x) * 3];
      bool bar = x / 20 == i % (w / 20);
      px[0] = bar ? 250 : uint8_t(30 + (i * 3) % 60);   // B
      px[1] = bar ? 250 : uint8_t(90);                  // G
      px[2] = bar ? 250 : uint8_t(160 + (i * 5) % 60);  // R
    }
  return p;
}

struct CsgoDamage {
  int missing_y = -1;      // frame whose frame_i_y is not written
  int wrong_y_shape = -1;  // frame whose frame_i_y has 50 values
  int gap = -1;            // frame whose frame_i_x (and the rest) is not written, later ones are
  int float_pixels = -1;   // frame whose frame_i_x is float64
};

inline void write_dataset(hid_t file, const std::string& name, hid_t mem_type, hid_t file_type,
                          const std::vector<hsize_t>& dims, const void* data) {
  hid_t space = H5Screate_simple(int(dims.size()), dims.data(), nullptr);
  hid_t ds = H5Dcreate2(file, name.c_str(), file_type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (ds < 0 || H5Dwrite(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    throw std::runtime_error("cannot write " + name);
  H5Dclose(ds);
  H5Sclose(space);
}

inline void write_csgo_hdf5(const std::string& path, const std::vector<CsgoFixtureFrame>& frames,
                            const CsgoDamage& damage = {}, int h = 150, int w = 280) {
  hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file < 0) throw std::runtime_error("cannot create " + path);
  for (size_t i = 0; i < frames.size(); ++i) {
    const int fi = int(i);
    if (fi == damage.gap) continue;
    const std::string p = "frame_" + std::to_string(i) + "_";
    if (fi == damage.float_pixels) {
      std::vector<double> px(size_t(h) * w * 3, 1.0);
      write_dataset(file, p + "x", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {hsize_t(h), hsize_t(w), 3}, px.data());
    } else {
      auto px = csgo_pixels(fi, h, w);
      write_dataset(file, p + "x", H5T_NATIVE_UINT8, H5T_STD_U8LE, {hsize_t(h), hsize_t(w), 3}, px.data());
    }
    std::vector<double> aux(54, 0.25);
    write_dataset(file, p + "xaux", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {54}, aux.data());
    if (fi != damage.missing_y) {
      auto y = csgo_vector(frames[i]);
      hsize_t n = fi == damage.wrong_y_shape ? 50 : 51;
      write_dataset(file, p + "y", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {n}, y.data());
    }
    double helper[2] = {frames[i].kill ? 1.0 : 0.0, frames[i].death ? 1.0 : 0.0};
    write_dataset(file, p + "helperarr", H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, {2}, helper);
  }
  H5Fclose(file);
}

}  // namespace d2e::convert_test
