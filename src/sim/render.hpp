// Headless rendering of a simulation through OSMesa (Mesa's software off-screen OpenGL): no display,
// no GPU. One OSMesa context per process, made current on the thread that renders; a Renderer is
// bound to one model and renders any of its cameras into RGB images of a fixed size.
//
//   sim::Renderer r(env->model(), 96, 96);
//   sim::Image img = r.render(env->data(), "agentview");   // img.rgb: 96*96*3 bytes, top row first
#pragma once

#include <mujoco/mujoco.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace d2e::sim {

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, top row first, 3 bytes per pixel
};

class Renderer {
 public:
  Renderer(const mjModel* model, int width, int height);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders from a named camera of the model (throws SimError if the model has no such camera).
  Image render(const mjData* data, const std::string& camera);
  void render_into(const mjData* data, int camera_id, uint8_t* rgb);
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  struct State;
  std::unique_ptr<State> s_;
  const mjModel* model_;
  int width_, height_;
};

// Writes an RGB image as PNG; throws SimError on failure.
void write_png(const std::string& path, const Image& img);

}  // namespace d2e::sim
