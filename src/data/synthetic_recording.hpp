// Synthetic gameplay with a known answer (issue 25, item 1): OWAMcap recordings (NAME.mcap +
// NAME.mkv) of a scene whose picture moves exactly with the mouse and changes visibly with each
// key, recorded and tokenized like real gameplay (`owl data events`, `owl data fsl`, `owl idm
// train|label|eval` read them as they read an ocap recording). An IDM that cannot learn this has a
// defect in the recipe or the pipeline, not a data problem.
//
// The "pan" scene: a view of size x size pixels onto a 1024 x 1024 toroidal world (value noise on
// 16 and 8 px lattices and a few hundred coloured discs: nothing repeats, so any shift is visible). Screens come at
// exactly 20 Hz (t0 + k * 50 ms). Between screens k and k+1, at t_k + 25 ms, at most one mouse/raw event (dx, dy) moves
// the view: frame k+1 shows the world shifted by exactly (dx, dy) pixels against frame k (the view's top-left corner is
// the running sum of the deltas). With the default motion (Independent) each gap moves with probability
// move_probability by a (dx, dy) drawn uniformly from [-max_delta, max_delta]^2 \ {(0, 0)}, independently of every
// other gap, so the action history predicts nothing and an IDM must read the frames; Smooth alternates idle spells (no
// event) and moving spells (a smooth random velocity, |d| <= max_delta px per frame), where the
// history alone predicts much of the next delta. Four keys (W, A, S, D: VK 0x57, 0x41, 0x53, 0x44) are pressed and
// released at random (about one press per second, held 0.2-0.8 s); while a key is held its block in the bottom row of
// the picture is white (black otherwise), from the first screen after its press to the last screen before its release.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace d2e::data {

enum class PanMotion { Independent, Smooth };

struct PanSceneOptions {
  int size = 128;       // frame width and height (even)
  double seconds = 30;  // per episode
  int max_delta = 16;   // |dx|, |dy| per frame, pixels
  PanMotion motion = PanMotion::Independent;
  double move_probability = 0.6;        // Independent: share of gaps with a mouse move
  double key_presses_per_second = 1.0;  // over the four keys (a held key is not pressed again)
  uint64_t seed = 1;                    // episode k uses a seed derived from (seed, k)
  int64_t t0_ns = 1'700'000'000'000'000'000;
  int crf = 18;
};

struct PanEpisodeStats {
  std::string mcap, mkv;
  uint64_t screens = 0, mouse_events = 0, key_events = 0;
};

// The VK codes of the scene's keys, in the order of their blocks (left to right).
const std::vector<int>& pan_scene_keys();

// Writes DIR/NAME.mcap and DIR/NAME.mkv (the folder is created). Throws d2e::Error naming the file.
PanEpisodeStats write_pan_episode(const std::string& dir, const std::string& name, const PanSceneOptions& options,
                                  uint64_t episode_index);

}  // namespace d2e::data
