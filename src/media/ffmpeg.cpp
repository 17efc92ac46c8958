#define D2E_FFMPEG_NO_MACROS
#include "media/ffmpeg.hpp"

#include "media/errors.hpp"
#include "util/shared_library.hpp"

#include <string>

namespace d2e::media {

namespace {

#define D2E_STR2(x) #x
#define D2E_STR(x) D2E_STR2(x)

// The sonames of the major versions whose headers d2e was compiled with.
constexpr const char* kAvcodec = "libavcodec.so." D2E_STR(LIBAVCODEC_VERSION_MAJOR);
constexpr const char* kAvformat = "libavformat.so." D2E_STR(LIBAVFORMAT_VERSION_MAJOR);

void* open_library(const char* soname) {
  std::string why;
  if (void* h = open_shared_library(soname, &why)) return h;
  throw MediaError(soname, std::string("cannot load FFmpeg's ") + soname + " (" + why +
                               "); install the FFmpeg libraries d2e was built with (scripts/setup.sh)");
}

FfmpegApi load() {
  FfmpegApi api;
  void* codec = open_library(kAvcodec);
  void* format = open_library(kAvformat);
  auto sym = [&](const char* name) -> void* {
    for (void* h : {format, codec})
      if (void* p = shared_library_symbol(h, name)) return p;
    throw MediaError(kAvformat,
                     std::string("FFmpeg function ") + name + " not found in " + kAvformat + " or " + kAvcodec);
  };
#define D2E_FFMPEG_LOAD(name) api.name = reinterpret_cast<decltype(api.name)>(sym(#name));
  D2E_FFMPEG_FUNCTIONS(D2E_FFMPEG_LOAD)
#undef D2E_FFMPEG_LOAD
  return api;
}

}  // namespace

const FfmpegApi& ffmpeg() {
  static const FfmpegApi api = load();
  return api;
}

}  // namespace d2e::media
