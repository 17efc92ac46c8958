#include "capture/screen_recorder.hpp"

#include "capture/errors.hpp"
#include "capture/x11.hpp"

#include <X11/Xutil.h>
#include <X11/extensions/XShm.h>
#include <X11/extensions/Xfixes.h>
#include <sys/ipc.h>
#include <sys/shm.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <dlfcn.h>
#include <time.h>

#ifdef D2E_HAVE_PULSE
#include "util/shared_library.hpp"

#include <pulse/error.h>
#include <pulse/simple.h>
#endif

#include "media/ffmpeg.hpp"  // libavcodec, libavformat (loaded on first use)

extern "C" {
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace d2e::capture {

namespace {

#ifdef D2E_HAVE_PULSE
// libpulse-simple and libpulse (~30 shared objects) are loaded when a recording first asks for
// audio, not at every program's start (util/shared_library.hpp); without them ocap records no audio.
struct PulseApi {
  decltype(&::pa_simple_new) simple_new = nullptr;
  decltype(&::pa_simple_free) simple_free = nullptr;
  decltype(&::pa_simple_read) simple_read = nullptr;
  decltype(&::pa_simple_get_latency) simple_get_latency = nullptr;
  decltype(&::pa_strerror) strerror = nullptr;
  std::string error;  // why it could not be loaded (then the pointers are null)
};

const PulseApi& pulse() {
  static const PulseApi api = [] {
    PulseApi a;
    void* simple = open_shared_library("libpulse-simple.so.0", &a.error);
    void* core = simple ? open_shared_library("libpulse.so.0", &a.error) : nullptr;
    if (!core) return a;
    a.simple_new = reinterpret_cast<decltype(a.simple_new)>(shared_library_symbol(simple, "pa_simple_new"));
    a.simple_free = reinterpret_cast<decltype(a.simple_free)>(shared_library_symbol(simple, "pa_simple_free"));
    a.simple_read = reinterpret_cast<decltype(a.simple_read)>(shared_library_symbol(simple, "pa_simple_read"));
    a.simple_get_latency = reinterpret_cast<decltype(a.simple_get_latency)>(
        shared_library_symbol(simple, "pa_simple_get_latency"));
    a.strerror = reinterpret_cast<decltype(a.strerror)>(shared_library_symbol(core, "pa_strerror"));
    if (!a.simple_new || !a.simple_free || !a.simple_read || !a.simple_get_latency || !a.strerror) {
      a.error = "a pa_simple function is missing from libpulse-simple.so.0";
      a.simple_new = nullptr;
    }
    return a;
  }();
  return api;
}
#endif

std::string av_err(int e) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(e, buf, sizeof buf);
  return buf;
}

constexpr AVRational kNs{1, 1'000'000'000};

// One grabbed screen image waiting for conversion and encoding.
struct QueuedFrame {
  int slot = -1;
  int64_t pts = 0;  // video stream time base
  int64_t utc_ns = 0;
};

// A grab buffer: an XShm image (shared with the server) or, without MIT-SHM, an XGetImage result.
struct GrabSlot {
  XImage* image = nullptr;
  XShmSegmentInfo shm{};
  bool shm_attached = false;
};

}  // namespace

namespace {
// NVENC needs the NVIDIA driver's libcuda; checking for it first keeps "auto" quiet on machines
// without one (FFmpeg would log "Cannot load libcuda.so.1" for each try).
bool have_library(const char* name) {
  void* h = dlopen(name, RTLD_LAZY | RTLD_LOCAL);
  if (h) dlclose(h);
  return h != nullptr;
}
bool have_nvidia_driver() { return have_library("libcuda.so.1") && have_library("libnvidia-encode.so.1"); }
}  // namespace

std::vector<std::string> auto_encoder_candidates() {
  std::vector<std::string> out;
  if (have_nvidia_driver()) out = {"hevc_nvenc", "h264_nvenc"};
  out.push_back("libx264");
  out.push_back("libx265");
  return out;
}

struct ScreenRecorder::Impl {
  EventQueue& queue;
  VideoOptions opt;
  DisplayPtr dpy;
  Window root = 0;
  Rect area;  // captured area in root coordinates (even size)
  int src_w = 0, src_h = 0;
  Window follow = 0;  // window to follow (Kind::Window)
  int root_w = 0, root_h = 0;

  // XShm
  bool use_shm = false;
  std::vector<GrabSlot> slots;  // ring of grab buffers, one per queued frame
  std::vector<int> free_slots;  // guarded by mu
  bool have_xfixes = false;

  // FFmpeg
  AVFormatContext* fmt = nullptr;
  AVCodecContext* enc = nullptr;
  AVStream* vst = nullptr;
  AVStream* sst = nullptr;
  SwsContext* sws = nullptr;
  AVPixelFormat pix_fmt = AV_PIX_FMT_YUV420P;
  AVRational enc_tb{1, 1000};
  std::string encoder_name;
  std::mutex mux_mu;  // video, subtitle and audio packets share the muxer

  // audio
  AVCodecContext* aenc = nullptr;
  AVStream* ast = nullptr;
  void* pa = nullptr;  // pa_simple*
  std::thread audio_thread;
  std::string audio_note;
  std::atomic<uint64_t> apackets{0};
  static constexpr int kRate = 48000, kChannels = 2, kChunk = 960;  // 20 ms Opus frames

  // threads
  std::thread grab_thread, enc_thread;
  std::atomic<bool> running{false}, stopping{false};
  mutable std::mutex mu;
  std::condition_variable cv;
  std::deque<QueuedFrame> q;
  bool grab_done = false;
  std::deque<std::pair<int64_t, int64_t>> pts_utc;  // (pts in stream tb, utc) awaiting packets
  int64_t last_sub_second = -1;

  // stats
  std::atomic<uint64_t> grabbed{0}, encoded{0}, late{0}, qdrop{0}, bytes{0};
  std::atomic<int64_t> t0_mono{0}, t0_utc{0}, last_mono{0};
  std::string err;
  std::atomic<bool> failed{false};
  bool finished = false;
  // Kind::Window: set when the followed window is closed or unmapped; grabbing then stops, so no
  // frame shows what lies where the window was.
  std::atomic<bool> target_lost{false};
  std::string target_lost_note;  // guarded by mu

  Impl(EventQueue& qu, VideoOptions o) : queue(qu), opt(std::move(o)) {}
  ~Impl() { release(); }

  void set_error(const std::string& e) {
    std::lock_guard lk(mu);
    if (err.empty()) err = e;
    failed = true;
  }

  void resolve_area() {
    Display* d = dpy.get();
    root = DefaultRootWindow(d);
    XWindowAttributes ra{};
    XGetWindowAttributes(d, root, &ra);
    root_w = ra.width;
    root_h = ra.height;
    Rect r{0, 0, root_w, root_h};
    switch (opt.target.kind) {
      case CaptureTarget::Kind::Screen: break;
      case CaptureTarget::Kind::Monitor: {
        auto mons = list_monitors(d);
        if (opt.target.monitor < 0 || opt.target.monitor >= static_cast<int>(mons.size()))
          throw CaptureError("monitor " + std::to_string(opt.target.monitor) + " does not exist (" +
                             std::to_string(mons.size()) + " monitors)");
        r = mons[static_cast<size_t>(opt.target.monitor)];
        break;
      }
      case CaptureTarget::Kind::Region: r = opt.target.region; break;
      case CaptureTarget::Kind::Window: {
        auto w = find_window_by_name(d, opt.target.window_name);
        if (!w) throw CaptureError("no visible window whose title contains '" + opt.target.window_name + "'");
        auto wr = window_rect(d, *w);
        if (!wr) throw CaptureError("window '" + opt.target.window_name + "' vanished");
        follow = *w;
        r = *wr;
        break;
      }
    }
    src_w = r.width;
    src_h = r.height;
    if (r.x < 0 || r.y < 0 || r.x + r.width > root_w || r.y + r.height > root_h) {
      if (opt.target.kind == CaptureTarget::Kind::Region)
        throw CaptureError("region " + std::to_string(r.width) + "x" + std::to_string(r.height) + "+" +
                           std::to_string(r.x) + "+" + std::to_string(r.y) + " is outside the " +
                           std::to_string(root_w) + "x" + std::to_string(root_h) + " screen");
      // windows partly off-screen: clip to the screen
      const int x0 = std::max(r.x, 0), y0 = std::max(r.y, 0);
      const int x1 = std::min(r.x + r.width, root_w), y1 = std::min(r.y + r.height, root_h);
      r = Rect{x0, y0, x1 - x0, y1 - y0};
    }
    r.width &= ~1;  // 4:2:0 needs even sizes
    r.height &= ~1;
    if (r.width < 2 || r.height < 2) throw CaptureError("capture area is empty");
    area = r;
  }

  void open_x() {
    Display* d = dpy.get();
    int scr = DefaultScreen(d);
    Visual* vis = DefaultVisual(d, scr);
    int depth = DefaultDepth(d, scr);
    if (depth < 24 || vis->red_mask != 0xff0000 || vis->green_mask != 0xff00 || vis->blue_mask != 0xff)
      throw CaptureError("unsupported X visual (need 24/32-bit TrueColor with 8-bit RGB), depth " +
                         std::to_string(depth));
    use_shm = XShmQueryExtension(d);
    const int n = std::max(2, opt.queue_frames);
    slots.resize(static_cast<size_t>(n));
    for (int i = 0; i < n && use_shm; ++i) {
      GrabSlot& g = slots[static_cast<size_t>(i)];
      g.image = XShmCreateImage(d, vis, static_cast<unsigned>(depth), ZPixmap, nullptr, &g.shm,
                                static_cast<unsigned>(area.width), static_cast<unsigned>(area.height));
      if (!g.image) {
        use_shm = false;
        break;
      }
      g.shm.shmid = shmget(IPC_PRIVATE, static_cast<size_t>(g.image->bytes_per_line) * g.image->height,
                           IPC_CREAT | 0600);
      if (g.shm.shmid < 0) {
        use_shm = false;
        break;
      }
      void* addr = shmat(g.shm.shmid, nullptr, 0);
      shmctl(g.shm.shmid, IPC_RMID, nullptr);  // freed when both sides detach, even on a crash
      if (addr == reinterpret_cast<void*>(-1)) {
        use_shm = false;
        break;
      }
      g.shm.shmaddr = g.image->data = static_cast<char*>(addr);
      g.shm.readOnly = False;
      if (!XShmAttach(d, &g.shm)) {
        use_shm = false;
        break;
      }
      g.shm_attached = true;
    }
    XSync(d, False);
    if (!use_shm) free_grab_slots();  // fall back to XGetImage for all slots
    slots.resize(static_cast<size_t>(n));
    for (int i = n; i-- > 0;) free_slots.push_back(i);
    int ev = 0, er = 0;
    have_xfixes = XFixesQueryExtension(d, &ev, &er);
  }

  void open_encoder_named(const std::string& name) {
    const AVCodec* codec = avcodec_find_encoder_by_name(name.c_str());
    if (!codec || codec->type != AVMEDIA_TYPE_VIDEO)
      throw CaptureError("unknown video encoder '" + name + "' (see `ffmpeg -encoders`)");
    AVCodecContext* c = avcodec_alloc_context3(codec);
    c->width = area.width;
    c->height = area.height;
    c->time_base = enc_tb;
    const AVRational fr = av_d2q(opt.fps, 100000);
    c->framerate = fr;
    c->gop_size = opt.gop;
    c->max_b_frames = 0;
    pix_fmt = AV_PIX_FMT_YUV420P;
    if (codec->pix_fmts) {
      bool has420 = false, hasnv12 = false;
      for (const AVPixelFormat* p = codec->pix_fmts; *p != AV_PIX_FMT_NONE; ++p) {
        has420 |= *p == AV_PIX_FMT_YUV420P;
        hasnv12 |= *p == AV_PIX_FMT_NV12;
      }
      pix_fmt = has420 ? AV_PIX_FMT_YUV420P : hasnv12 ? AV_PIX_FMT_NV12 : codec->pix_fmts[0];
    }
    c->pix_fmt = pix_fmt;
    c->color_range = AVCOL_RANGE_MPEG;
    c->colorspace = AVCOL_SPC_BT709;
    c->color_primaries = AVCOL_PRI_BT709;
    c->color_trc = AVCOL_TRC_BT709;
    if (fmt->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* o = nullptr;
    if (name == "libx264" || name == "libx265") {
      av_dict_set(&o, "preset",
                  opt.preset.empty() ? (name == "libx264" ? "superfast" : "ultrafast") : opt.preset.c_str(), 0);
      av_dict_set(&o, "tune", "zerolatency", 0);
      av_dict_set(&o, "crf", std::to_string(opt.crf).c_str(), 0);
      if (name == "libx265") av_dict_set(&o, "x265-params", "log-level=error", 0);
    } else if (name.find("nvenc") != std::string::npos) {
      av_dict_set(&o, "preset", opt.preset.empty() ? "p1" : opt.preset.c_str(), 0);
      av_dict_set(&o, "tune", "ll", 0);
      av_dict_set(&o, "zerolatency", "1", 0);
    } else if (!opt.preset.empty()) {
      av_dict_set(&o, "preset", opt.preset.c_str(), 0);
    }
    int r = avcodec_open2(c, codec, &o);
    av_dict_free(&o);
    if (r < 0) {
      avcodec_free_context(&c);
      throw CaptureError("cannot open encoder " + name + ": " + av_err(r));
    }
    enc = c;
    encoder_name = name;
  }

  void open_output() {
    int r = avformat_alloc_output_context2(&fmt, nullptr, "matroska", opt.path.c_str());
    if (r < 0 || !fmt) throw CaptureError("cannot create Matroska muxer: " + av_err(r));
    if (opt.encoder.empty() || opt.encoder == "auto") {
      std::string tried;
      for (const auto& name : auto_encoder_candidates()) {
        if (!avcodec_find_encoder_by_name(name.c_str())) continue;
        try {
          open_encoder_named(name);
          break;
        } catch (const CaptureError& e) {
          tried += std::string(tried.empty() ? "" : "; ") + e.what();
        }
      }
      if (!enc) throw CaptureError("no usable video encoder: " + tried);
    } else {
      open_encoder_named(opt.encoder);
    }
    vst = avformat_new_stream(fmt, nullptr);
    avcodec_parameters_from_context(vst->codecpar, enc);
    vst->time_base = enc_tb;
    vst->avg_frame_rate = enc->framerate;
    if (opt.utc_subtitles) {
      sst = avformat_new_stream(fmt, nullptr);
      sst->codecpar->codec_type = AVMEDIA_TYPE_SUBTITLE;
      sst->codecpar->codec_id = AV_CODEC_ID_SUBRIP;
      sst->time_base = AVRational{1, 1000};
      av_dict_set(&sst->metadata, "title", "UTC time (ns since epoch)", 0);
    }
    if (opt.audio) open_audio();
    av_dict_set(&fmt->metadata, "encoder_application", "d2e ocap", 0);
    if ((r = avio_open(&fmt->pb, opt.path.c_str(), AVIO_FLAG_WRITE)) < 0)
      throw CaptureError("cannot open " + opt.path + " for writing: " + av_err(r));
    AVDictionary* mo = nullptr;
    av_dict_set(&mo, "cluster_time_limit", "1000", 0);  // ms: crash loses at most ~1 s
    av_dict_set(&mo, "cluster_size_limit", "4194304", 0);
    fmt->flags |= AVFMT_FLAG_FLUSH_PACKETS;
    r = avformat_write_header(fmt, &mo);
    av_dict_free(&mo);
    if (r < 0) throw CaptureError("cannot write Matroska header to " + opt.path + ": " + av_err(r));

    sws = sws_getContext(area.width, area.height, AV_PIX_FMT_BGR0, area.width, area.height, pix_fmt, SWS_POINT, nullptr,
                         nullptr, nullptr);
    if (!sws) throw CaptureError("cannot create colour converter");
    const int* bt709 = sws_getCoefficients(SWS_CS_ITU709);
    sws_setColorspaceDetails(sws, bt709, 1, bt709, 0, 0, 1 << 16, 1 << 16);
  }

  void open_audio() {
#ifdef D2E_HAVE_PULSE
    const AVCodec* codec = avcodec_find_encoder_by_name("libopus");
    if (!codec) {
      audio_note = "no Opus encoder in this FFmpeg: recording without audio";
      return;
    }
    pa_sample_spec spec{PA_SAMPLE_S16LE, kRate, kChannels};
    pa_buffer_attr attr{};
    attr.maxlength = static_cast<uint32_t>(-1);
    attr.fragsize = kChunk * kChannels * 2;
    int err = 0;
    const PulseApi& pa_api = pulse();
    if (!pa_api.simple_new) {
      audio_note = "cannot load libpulse (" + pa_api.error + "): recording without audio";
      return;
    }
    pa_simple* s = pa_api.simple_new(nullptr, "ocap", PA_STREAM_RECORD, opt.audio_device.c_str(), "desktop audio",
                                     &spec, nullptr, &attr, &err);
    if (!s) {
      audio_note = std::string("no audio server (") + pa_api.strerror(err) + "): recording without audio";
      return;
    }
    AVCodecContext* c = avcodec_alloc_context3(codec);
    c->sample_rate = kRate;
    av_channel_layout_default(&c->ch_layout, kChannels);
    c->sample_fmt = AV_SAMPLE_FMT_S16;
    c->bit_rate = opt.audio_bitrate;
    c->time_base = AVRational{1, kRate};
    c->frame_size = kChunk;
    if (fmt->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* o = nullptr;
    av_dict_set(&o, "frame_duration", "20", 0);
    const int r = avcodec_open2(c, codec, &o);
    av_dict_free(&o);
    if (r < 0) {
      avcodec_free_context(&c);
      pa_api.simple_free(s);
      audio_note = "cannot open the Opus encoder (" + av_err(r) + "): recording without audio";
      return;
    }
    aenc = c;
    pa = s;
    ast = avformat_new_stream(fmt, nullptr);
    avcodec_parameters_from_context(ast->codecpar, aenc);
    ast->time_base = aenc->time_base;
#else
    audio_note = "built without libpulse: recording without audio";
#endif
  }

  void audio_loop() {
#ifdef D2E_HAVE_PULSE
    auto* s = static_cast<pa_simple*>(pa);
    std::vector<int16_t> buf(kChunk * kChannels);
    AVPacket* pkt = av_packet_alloc();
    int64_t next_pts = -1;  // samples on the video timeline
    auto drain = [&]() -> bool {
      while (avcodec_receive_packet(aenc, pkt) >= 0) {
        av_packet_rescale_ts(pkt, aenc->time_base, ast->time_base);
        pkt->stream_index = ast->index;
        int r;
        {
          std::lock_guard lk(mux_mu);
          r = av_write_frame(fmt, pkt);
        }
        av_packet_unref(pkt);
        if (r < 0) {
          set_error("writing audio to " + opt.path + " failed: " + av_err(r));
          return false;
        }
        ++apackets;
      }
      return true;
    };
    bool ok = true;
    while (!stopping && !failed && ok) {
      int err = 0;
      if (pulse().simple_read(s, buf.data(), buf.size() * sizeof(int16_t), &err) < 0) {
        set_error(std::string("audio capture failed: ") + pulse().strerror(err));
        break;
      }
      const int64_t now = monotonic_ns();
      if (t0_mono == 0) continue;  // the timeline starts with the first video frame
      if (next_pts < 0) {
        // this chunk's first sample was captured ~chunk + server latency before now
        const int64_t lat_us = static_cast<int64_t>(pulse().simple_get_latency(s, &err));
        const int64_t start_ns = now - t0_mono - int64_t{kChunk} * 1'000'000'000 / kRate - lat_us * 1000;
        next_pts = std::max<int64_t>(0, av_rescale(start_ns, kRate, 1'000'000'000));
      }
      AVFrame* f = av_frame_alloc();
      f->format = AV_SAMPLE_FMT_S16;
      f->sample_rate = kRate;
      av_channel_layout_copy(&f->ch_layout, &aenc->ch_layout);
      f->nb_samples = kChunk;
      if (av_frame_get_buffer(f, 0) < 0) {
        av_frame_free(&f);
        set_error("out of memory for an audio frame");
        break;
      }
      memcpy(f->data[0], buf.data(), buf.size() * sizeof(int16_t));
      f->pts = next_pts;
      next_pts += kChunk;
      const int r = avcodec_send_frame(aenc, f);
      av_frame_free(&f);
      if (r < 0) {
        set_error("audio encoder rejected a frame: " + av_err(r));
        break;
      }
      ok = drain();
    }
    if (ok && avcodec_send_frame(aenc, nullptr) >= 0) drain();
    av_packet_free(&pkt);
#endif
  }

  // pts (in the video stream's time base) for a grab at mono_ns; strictly increasing.
  int64_t last_pts = -1;
  int64_t pts_for(int64_t mono_ns) {
    int64_t p = av_rescale_q_rnd(mono_ns - t0_mono, kNs, vst->time_base, static_cast<AVRounding>(AV_ROUND_NEAR_INF));
    if (p <= last_pts) p = last_pts + 1;
    last_pts = p;
    return p;
  }

  bool grab_image(GrabSlot& g, int x, int y) {
    Display* d = dpy.get();
    if (use_shm) return XShmGetImage(d, root, g.image, x, y, AllPlanes);
    XImage* img = XGetImage(d, root, x, y, static_cast<unsigned>(area.width), static_cast<unsigned>(area.height),
                            AllPlanes, ZPixmap);
    if (!img) return false;
    if (g.image) XDestroyImage(g.image);
    g.image = img;
    return true;
  }

  void free_grab_slots() {
    const bool lost = dpy && display_lost(dpy.get());
    for (auto& g : slots) {
      if (!g.image) continue;
      if (g.shm_attached && !lost) XShmDetach(dpy.get(), &g.shm);
      if (g.shm.shmaddr && g.shm.shmaddr != reinterpret_cast<char*>(-1)) {
        g.image->data = nullptr;  // not malloc'ed: XDestroyImage must not free it
        shmdt(g.shm.shmaddr);
      }
      XDestroyImage(g.image);
      g = GrabSlot{};
    }
    if (dpy && !lost) XSync(dpy.get(), False);
  }

  void draw_cursor(XImage* image, int ox, int oy) {
    XFixesCursorImage* ci = XFixesGetCursorImage(dpy.get());
    if (!ci) return;
    const int cx = ci->x - ci->xhot - ox, cy = ci->y - ci->yhot - oy;
    for (int j = 0; j < ci->height; ++j) {
      const int y = cy + j;
      if (y < 0 || y >= area.height) continue;
      auto* row = reinterpret_cast<uint8_t*>(image->data + static_cast<ptrdiff_t>(y) * image->bytes_per_line);
      for (int i = 0; i < ci->width; ++i) {
        const int x = cx + i;
        if (x < 0 || x >= area.width) continue;
        const auto p = static_cast<uint32_t>(ci->pixels[j * ci->width + i]);  // premultiplied ARGB
        const uint32_t a = p >> 24;
        if (a == 0) continue;
        uint8_t* px = row + x * 4;  // B G R X
        const uint32_t inv = 255 - a;
        px[0] = static_cast<uint8_t>((p & 0xff) + px[0] * inv / 255);
        px[1] = static_cast<uint8_t>(((p >> 8) & 0xff) + px[1] * inv / 255);
        px[2] = static_cast<uint8_t>(((p >> 16) & 0xff) + px[2] * inv / 255);
      }
    }
    XFree(ci);
  }

  void grab_loop() {
    const int64_t interval = static_cast<int64_t>(std::llround(1e9 / opt.fps));
    int64_t slot = monotonic_ns();
    Display* d = dpy.get();
    int frames_since_follow = 0;
    while (!stopping && !failed) {
      timespec ts{static_cast<time_t>(slot / 1'000'000'000), static_cast<long>(slot % 1'000'000'000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      if (stopping) break;
      int64_t now = monotonic_ns();
      if (now - slot >= interval) {  // missed whole slots
        const int64_t missed = (now - slot) / interval;
        if (t0_mono != 0) late += static_cast<uint64_t>(missed);
        slot += missed * interval;
      }
      slot += interval;
      int x = area.x, y = area.y;
      if (follow && ++frames_since_follow >= 1) {
        frames_since_follow = 0;
        XWindowAttributes wa{};
        const bool viewable = XGetWindowAttributes(d, follow, &wa) && wa.map_state == IsViewable;
        auto wr = viewable ? window_rect(d, follow) : std::nullopt;
        if (!wr) {
          if (display_lost(d)) {
            set_error("lost the connection to the X display (server gone)");
            break;
          }
          const double at = t0_mono != 0 ? static_cast<double>(monotonic_ns() - t0_mono) / 1e9 : 0.0;
          char text[160];
          std::snprintf(text, sizeof text, "the followed window '%s' %s after %.2f s: recording stopped",
                        opt.target.window_name.c_str(), viewable ? "was closed" : "was closed or hidden", at);
          {
            std::lock_guard lk(mu);
            target_lost_note = text;
          }
          target_lost = true;
          break;
        }
        area.x = std::clamp(wr->x, 0, std::max(0, root_w - area.width));
        area.y = std::clamp(wr->y, 0, std::max(0, root_h - area.height));
        x = area.x;
        y = area.y;
      }
      int slot_index = -1;
      {
        std::lock_guard lk(mu);
        if (!free_slots.empty()) {
          slot_index = free_slots.back();
          free_slots.pop_back();
        }
      }
      if (slot_index < 0) {  // encoder behind: every grab buffer is still queued
        if (t0_mono != 0) ++qdrop;
        continue;
      }
      GrabSlot& g = slots[static_cast<size_t>(slot_index)];
      const int64_t mono = monotonic_ns();
      const int64_t utc = realtime_ns();
      if (!grab_image(g, x, y) || display_lost(d)) {
        set_error(display_lost(d) ? "lost the connection to the X display (server gone)"
                                  : "screen grab failed (XShmGetImage/XGetImage) at " + std::to_string(x) + "," +
                                        std::to_string(y));
        std::lock_guard lk(mu);
        free_slots.push_back(slot_index);
        break;
      }
      if (opt.show_cursor && have_xfixes) draw_cursor(g.image, x, y);
      if (t0_mono == 0) {
        t0_mono = mono;
        t0_utc = utc;
      }
      last_mono = mono;
      ++grabbed;
      const int64_t pts = pts_for(mono);
      {
        std::lock_guard lk(mu);
        q.push_back({slot_index, pts, utc});
      }
      cv.notify_one();
      ScreenFrame sf;
      sf.utc_ns = utc;
      sf.pts_ns = av_rescale_q(pts, vst->time_base, kNs);
      sf.source_width = src_w;
      sf.source_height = src_h;
      sf.width = area.width;
      sf.height = area.height;
      sf.uri = opt.uri.empty() ? opt.path : opt.uri;
      queue.push(std::move(sf));
    }
    {
      std::lock_guard lk(mu);
      grab_done = true;
    }
    cv.notify_all();
  }

  bool write_packet(AVPacket* pkt) {
    av_packet_rescale_ts(pkt, enc_tb, vst->time_base);
    pkt->stream_index = vst->index;
    const int64_t pts = pkt->pts;
    int64_t utc = 0;
    while (!pts_utc.empty() && pts_utc.front().first < pts) pts_utc.pop_front();
    if (!pts_utc.empty() && pts_utc.front().first == pts) utc = pts_utc.front().second;
    int r;
    {
      std::lock_guard lk(mux_mu);
      r = av_write_frame(fmt, pkt);
    }
    if (r < 0) {
      set_error("writing video to " + opt.path + " failed: " + av_err(r));
      return false;
    }
    ++encoded;
    if (sst && utc != 0) {
      const int64_t ms = av_rescale_q(pts, vst->time_base, AVRational{1, 1000});
      if (ms / 1000 != last_sub_second) {
        last_sub_second = ms / 1000;
        std::string text = std::to_string(utc);
        AVPacket* sp = av_packet_alloc();
        av_new_packet(sp, static_cast<int>(text.size()));
        memcpy(sp->data, text.data(), text.size());
        sp->stream_index = sst->index;
        sp->pts = sp->dts = av_rescale_q(pts, vst->time_base, sst->time_base);
        sp->duration = av_rescale_q(1000, AVRational{1, 1000}, sst->time_base);
        sp->flags |= AV_PKT_FLAG_KEY;
        {
          std::lock_guard lk(mux_mu);
          r = av_write_frame(fmt, sp);
        }
        av_packet_free(&sp);
        if (r < 0) {
          set_error("writing subtitles to " + opt.path + " failed: " + av_err(r));
          return false;
        }
      }
    }
    {
      std::lock_guard lk(mux_mu);
      if (fmt->pb) bytes = static_cast<uint64_t>(std::max<int64_t>(0, avio_tell(fmt->pb)));
    }
    return true;
  }

  bool drain_encoder(AVPacket* pkt) {
    while (true) {
      int r = avcodec_receive_packet(enc, pkt);
      if (r == AVERROR(EAGAIN) || r == AVERROR_EOF) return true;
      if (r < 0) {
        set_error("encoder " + encoder_name + " failed: " + av_err(r));
        return false;
      }
      const bool ok = write_packet(pkt);
      av_packet_unref(pkt);
      if (!ok) return false;
    }
  }

  // BGRX grab buffer -> encoder frame (BT.709, limited range).
  AVFrame* convert(const QueuedFrame& qf) {
    AVFrame* f = av_frame_alloc();
    if (!f) return nullptr;
    f->format = pix_fmt;
    f->width = area.width;
    f->height = area.height;
    if (av_frame_get_buffer(f, 0) < 0) {
      av_frame_free(&f);
      return nullptr;
    }
    const XImage* img = slots[static_cast<size_t>(qf.slot)].image;
    const uint8_t* src[1] = {reinterpret_cast<const uint8_t*>(img->data)};
    const int src_stride[1] = {img->bytes_per_line};
    sws_scale(sws, src, src_stride, 0, area.height, f->data, f->linesize);
    f->pts = qf.pts;
    return f;
  }

  void encode_loop() {
    AVPacket* pkt = av_packet_alloc();
    bool ok = true;
    while (true) {
      QueuedFrame qf;
      {
        std::unique_lock lk(mu);
        cv.wait(lk, [&] { return !q.empty() || grab_done; });
        if (q.empty()) break;
        qf = q.front();
        q.pop_front();
      }
      AVFrame* frame = ok ? convert(qf) : nullptr;
      {
        std::lock_guard lk(mu);
        free_slots.push_back(qf.slot);
      }
      if (ok && !frame) {
        set_error("out of memory for a video frame");
        ok = false;
        stopping = true;
      }
      if (ok) {
        pts_utc.emplace_back(qf.pts, qf.utc_ns);
        int r = avcodec_send_frame(enc, frame);
        if (r < 0) {
          set_error("encoder " + encoder_name + " rejected a frame: " + av_err(r));
          ok = false;
        } else {
          ok = drain_encoder(pkt);
        }
        if (!ok) stopping = true;  // stop grabbing; keep what was written
      }
      av_frame_free(&frame);
    }
    if (ok && avcodec_send_frame(enc, nullptr) >= 0) drain_encoder(pkt);
    av_packet_free(&pkt);
  }

  // After all threads are done: cues, duration, close.
  void finish_file() {
    if (finished) return;
    finished = true;
    int r = av_write_trailer(fmt);
    if (r < 0) set_error("finishing " + opt.path + " failed: " + av_err(r));
    if (fmt->pb) {
      bytes = static_cast<uint64_t>(std::max<int64_t>(0, avio_tell(fmt->pb)));
      avio_closep(&fmt->pb);
    }
  }

  void release() {
    if (sws) sws_freeContext(sws);
    sws = nullptr;
    if (enc) avcodec_free_context(&enc);
    if (aenc) avcodec_free_context(&aenc);
#ifdef D2E_HAVE_PULSE
    if (pa) pulse().simple_free(static_cast<pa_simple*>(pa));
    pa = nullptr;
#endif
    if (fmt) {
      if (fmt->pb) avio_closep(&fmt->pb);
      avformat_free_context(fmt);
      fmt = nullptr;
    }
    free_grab_slots();
    q.clear();
  }
};

ScreenRecorder::ScreenRecorder(EventQueue& queue, VideoOptions options)
    : impl_(std::make_unique<Impl>(queue, std::move(options))) {
  auto& m = *impl_;
  if (!(m.opt.fps > 0 && m.opt.fps <= 240))
    throw CaptureError("fps must be in (0, 240], got " + std::to_string(m.opt.fps));
  if (m.opt.path.empty()) throw CaptureError("no output path for the video");
  m.dpy = open_display(m.opt.display);
  m.resolve_area();
  m.open_x();
  m.open_output();
}

ScreenRecorder::~ScreenRecorder() { stop(); }

void ScreenRecorder::start() {
  auto& m = *impl_;
  if (m.running.exchange(true)) return;
  m.enc_thread = std::thread([&m] { m.encode_loop(); });
  m.grab_thread = std::thread([&m] { m.grab_loop(); });
  if (m.aenc) m.audio_thread = std::thread([&m] { m.audio_loop(); });
}

void ScreenRecorder::stop() {
  auto& m = *impl_;
  if (!m.running.exchange(false)) return;
  m.stopping = true;
  if (m.grab_thread.joinable()) m.grab_thread.join();
  if (m.audio_thread.joinable()) m.audio_thread.join();
  if (m.enc_thread.joinable()) m.enc_thread.join();
  m.finish_file();
}

VideoStats ScreenRecorder::stats() const {
  const auto& m = *impl_;
  VideoStats s;
  s.frames_grabbed = m.grabbed;
  s.frames_encoded = m.encoded;
  s.dropped_late = m.late;
  s.dropped_queue = m.qdrop;
  s.bytes_written = m.bytes;
  s.audio_packets = m.apackets;
  if (m.t0_mono != 0) s.elapsed_s = static_cast<double>(m.last_mono - m.t0_mono) / 1e9;
  return s;
}

std::string ScreenRecorder::encoder_name() const { return impl_->encoder_name; }
bool ScreenRecorder::has_audio() const { return impl_->aenc != nullptr; }
std::string ScreenRecorder::audio_note() const { return impl_->audio_note; }
int ScreenRecorder::width() const { return impl_->area.width; }
int ScreenRecorder::height() const { return impl_->area.height; }
int ScreenRecorder::source_width() const { return impl_->src_w; }
int ScreenRecorder::source_height() const { return impl_->src_h; }
int64_t ScreenRecorder::start_utc_ns() const { return impl_->t0_utc; }
std::string ScreenRecorder::error() const {
  std::lock_guard lk(impl_->mu);
  return impl_->err;
}
bool ScreenRecorder::failed() const { return impl_->failed; }
bool ScreenRecorder::target_lost() const { return impl_->target_lost; }
std::string ScreenRecorder::target_lost_note() const {
  std::lock_guard lk(impl_->mu);
  return impl_->target_lost_note;
}

}  // namespace d2e::capture
