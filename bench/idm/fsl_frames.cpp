// What the IDM trains on, written out for a probe outside d2e (issue 25: is a game's motion in the frames and
// targets `owl idm train` gets?). For the first ROWS sequences of an FSL dataset: the frames as the training
// loader decodes them (SIZE x SIZE RGB), and each frame's action-head target (the mouse delta it shows, from the
// sequence's tokens with NEP-tau undone, as frame_action_targets gives it).
//   idm_fsl_frames FSL_DIR OUT_DIR [--rows N (64)] [--size PX (64)] [--tau-ms MS (the dataset's)]
// Writes OUT_DIR/frames.npy u8 [F, SIZE, SIZE, 3], OUT_DIR/targets.npy f4 [F, 3] (dx, dy, 1 = has a target) and
// OUT_DIR/firsts.npy i8 [F] (1 = the first frame of its sequence: no previous frame). Read by
// bench/idm/screen_motion.py --fsl-dump OUT_DIR.
#include "data/frame_loader.hpp"
#include "data/fsl_dataset.hpp"
#include "data/npy.hpp"
#include "idm/tokens.hpp"

#include <fmt/format.h>

#include <cstring>
#include <exception>
#include <string>
#include <vector>

using namespace d2e;

int main(int argc, char** argv) {
  if (argc < 3) {
    fmt::print(stderr, "usage: idm_fsl_frames FSL_DIR OUT_DIR [--rows N] [--size PX] [--tau-ms MS]\n");
    return 2;
  }
  size_t rows = 64;
  int size = 64;
  int64_t tau_ms = -1;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string k = argv[i];
    if (k == "--rows") rows = std::stoul(argv[i + 1]);
    else if (k == "--size") size = std::stoi(argv[i + 1]);
    else if (k == "--tau-ms") tau_ms = std::stoll(argv[i + 1]);
    else {
      fmt::print(stderr, "idm_fsl_frames: unknown option {}\n", k);
      return 2;
    }
  }
  try {
    data::FslDataset ds(argv[1]);
    if (tau_ms < 0) tau_ms = ds.meta().at("config").value("tau_ns", int64_t(0)) / 1000000;
    rows = std::min(rows, ds.size());
    std::vector<size_t> order(rows);
    for (size_t i = 0; i < rows; ++i) order[i] = i;
    data::FrameLoaderOptions fo;
    fo.width = fo.height = size;
    data::FrameLoader loader(ds, fo, order);
    const auto ids = idm::TokenIds::from_vocabulary(ds.vocabulary());
    std::vector<uint8_t> pixels;
    std::vector<float> targets;
    std::vector<int8_t> firsts;
    size_t with_target = 0;
    while (auto b = loader.next()) {
      for (size_t s = 0; s < b->sequences.size(); ++s) {
        const size_t n = b->num_frames(s);
        auto fm = idm::frame_action_targets(ds.tokens(b->sequences[s]), ids, tau_ms * 1000000 / data::kTimestampUnitNs);
        if (fm.size() != n)
          throw std::runtime_error(fmt::format("row {}: {} frames, {} frame targets", b->sequences[s], n, fm.size()));
        for (size_t j = 0; j < n; ++j) {
          auto px = b->frame(s, j);
          pixels.insert(pixels.end(), px.begin(), px.end());
          targets.insert(targets.end(), {fm[j].dx, fm[j].dy, fm[j].valid ? 1.0f : 0.0f});
          firsts.push_back(j == 0);
          with_target += fm[j].valid;
        }
      }
    }
    const int64_t F = int64_t(firsts.size());
    const std::string out = argv[2];
    std::filesystem::create_directories(out);
    data::npy::Writer wf(out + "/frames.npy", "|u1", {F, size, size, 3}, 1);
    std::memcpy(wf.data(), pixels.data(), pixels.size());
    wf.commit();
    data::npy::Writer wt(out + "/targets.npy", "<f4", {F, 3}, 4);
    std::memcpy(wt.data(), targets.data(), targets.size() * 4);
    wt.commit();
    data::npy::Writer wg(out + "/firsts.npy", "|i1", {F}, 1);
    std::memcpy(wg.data(), firsts.data(), firsts.size());
    wg.commit();
    fmt::print("{}: {} rows, {} frames ({} with a head target), {} px, tau {} ms -> {}\n", argv[1], rows, F,
               with_target, size, tau_ms, out);
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "idm_fsl_frames: {}\n", e.what());
    return 1;
  }
}
