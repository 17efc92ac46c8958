#include "sim/render.hpp"

#include "sim/env.hpp"

#include <GL/osmesa.h>
#include <fmt/format.h>

#include <cstdio>
#include <cstring>
#include <mutex>
#include <png.h>

namespace d2e::sim {

namespace {

// The process's OSMesa context. Its own framebuffer is tiny: MuJoCo renders into its off-screen
// framebuffer object (mjFB_OFFSCREEN), sized per model.
struct GlContext {
  OSMesaContext ctx = nullptr;
  std::vector<unsigned char> buffer = std::vector<unsigned char>(16 * 16 * 4);
  GlContext() {
    const int attribs[] = {OSMESA_FORMAT,
                           OSMESA_RGBA,
                           OSMESA_DEPTH_BITS,
                           24,
                           OSMESA_STENCIL_BITS,
                           8,
                           OSMESA_PROFILE,
                           OSMESA_COMPAT_PROFILE,
                           0};
    ctx = OSMesaCreateContextAttribs(attribs, nullptr);
    if (!ctx) ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
    if (!ctx) throw SimError("OSMesa: cannot create an off-screen OpenGL context");
  }
  void make_current() {
    if (!OSMesaMakeCurrent(ctx, buffer.data(), GL_UNSIGNED_BYTE, 16, 16))
      throw SimError("OSMesa: cannot make the off-screen OpenGL context current");
  }
};

GlContext& gl() {
  static GlContext c;
  return c;
}

}  // namespace

struct Renderer::State {
  mjvScene scene;
  mjvCamera camera;
  mjvOption option;
  mjrContext context;
};

Renderer::Renderer(const mjModel* model, int width, int height)
    : s_(std::make_unique<State>()), model_(model), width_(width), height_(height) {
  if (width < 8 || height < 8 || width > 4096 || height > 4096)
    throw SimError(fmt::format("render size {}x{} out of range (8..4096)", width, height));
  gl().make_current();
  // MuJoCo sizes its off-screen buffer from the model's visual settings; a copy with ours.
  mjModel* m = mj_copyModel(nullptr, model);
  m->vis.global.offwidth = width;
  m->vis.global.offheight = height;
  mjv_defaultScene(&s_->scene);
  mjv_defaultCamera(&s_->camera);
  mjv_defaultOption(&s_->option);
  mjr_defaultContext(&s_->context);
  mjv_makeScene(model, &s_->scene, 2000);
  mjr_makeContext(m, &s_->context, mjFONTSCALE_100);
  mj_deleteModel(m);
  if (!s_->context.offFBO) throw SimError("OpenGL: MuJoCo could not create its off-screen framebuffer");
  mjr_setBuffer(mjFB_OFFSCREEN, &s_->context);
}

Renderer::~Renderer() {
  mjr_freeContext(&s_->context);
  mjv_freeScene(&s_->scene);
}

void Renderer::render_into(const mjData* data, int camera_id, uint8_t* rgb) {
  gl().make_current();
  mjr_setBuffer(mjFB_OFFSCREEN, &s_->context);
  s_->camera.type = mjCAMERA_FIXED;
  s_->camera.fixedcamid = camera_id;
  mjv_updateScene(model_, const_cast<mjData*>(data), &s_->option, nullptr, &s_->camera, mjCAT_ALL, &s_->scene);
  mjrRect viewport = {0, 0, width_, height_};
  mjr_render(viewport, &s_->scene, &s_->context);
  // OpenGL's rows run bottom up; flip them so the first row is the top of the image.
  std::vector<uint8_t> tmp(static_cast<size_t>(width_) * height_ * 3);
  mjr_readPixels(tmp.data(), nullptr, viewport, &s_->context);
  const size_t row = static_cast<size_t>(width_) * 3;
  for (int y = 0; y < height_; ++y) std::memcpy(rgb + y * row, tmp.data() + (height_ - 1 - y) * row, row);
}

Image Renderer::render(const mjData* data, const std::string& camera) {
  int cam = mj_name2id(model_, mjOBJ_CAMERA, camera.c_str());
  if (cam < 0) throw SimError(fmt::format("scene has no camera named '{}'", camera));
  Image img{width_, height_, std::vector<uint8_t>(static_cast<size_t>(width_) * height_ * 3)};
  render_into(data, cam, img.rgb.data());
  return img;
}

void write_png(const std::string& path, const Image& img) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw SimError(path + ": cannot create: " + std::strerror(errno));
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::fclose(f);
    throw SimError(path + ": PNG write failed");
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, img.width, img.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < img.height; ++y)
    png_write_row(png, const_cast<png_bytep>(img.rgb.data() + static_cast<size_t>(y) * img.width * 3));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fclose(f) != 0) throw SimError(path + ": PNG write failed");
}

}  // namespace d2e::sim
