#include "owa/media_ref.hpp"

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <jpeglib.h>
#include <mutex>
#include <png.h>

namespace d2e::owa {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// Classification and paths

bool MediaRef::is_embedded() const { return uri.rfind("data:", 0) == 0; }
bool MediaRef::is_remote() const { return uri.rfind("http://", 0) == 0 || uri.rfind("https://", 0) == 0; }
bool MediaRef::is_file_uri() const { return uri.rfind("file://", 0) == 0; }

bool MediaRef::is_cloud() const {
  auto p = uri.find("://");
  if (p == std::string::npos || p == 0) return false;
  std::string scheme = uri.substr(0, p);
  for (auto& c : scheme) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (char c : scheme)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '-' || c == '.')) return false;
  return scheme != "file" && scheme != "data";
}

bool MediaRef::is_relative_path() const {
  if (is_embedded() || is_cloud() || is_file_uri()) return false;
  return uri.empty() || uri[0] != '/';
}

namespace {
std::string percent_decode(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  auto hexv = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && hexv(s[i + 1]) >= 0 && hexv(s[i + 2]) >= 0) {
      out += static_cast<char>(hexv(s[i + 1]) * 16 + hexv(s[i + 2]));
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}
}  // namespace

std::string MediaRef::local_path() const {
  if (is_file_uri()) {
    // file:///abs/path or file://localhost/abs/path
    std::string_view rest(uri);
    rest.remove_prefix(7);
    if (rest.rfind("localhost/", 0) == 0) rest.remove_prefix(9);
    return percent_decode(rest);
  }
  if (is_embedded() || is_cloud()) return {};
  return uri;
}

MediaRef MediaRef::resolved(const std::string& base_dir) const {
  if (!is_relative_path()) return *this;
  MediaRef r = *this;
  if (base_dir.empty() || base_dir == ".") return r;
  std::string base = base_dir;
  while (base.size() > 1 && base.back() == '/') base.pop_back();
  r.uri = base + "/" + uri;
  return r;
}

std::string media_base_dir(const std::string& mcap_path) {
  fs::path p(mcap_path);
  if (p.extension() == ".mcap" || fs::is_regular_file(p)) p = p.parent_path();
  std::string s = p.generic_string();
  return s.empty() ? "." : s;
}

// ---------------------------------------------------------------------------
// base64 and data: URIs

std::string base64_encode(const uint8_t* data, size_t n) {
  static const char t[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((n + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < n; i += 3) {
    uint32_t v = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += t[(v >> 6) & 63];
    out += t[v & 63];
  }
  if (i + 1 == n) {
    uint32_t v = data[i] << 16;
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == n) {
    uint32_t v = (data[i] << 16) | (data[i + 1] << 8);
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += t[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

std::vector<uint8_t> base64_decode(std::string_view s) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+' || c == '-') return 62;
    if (c == '/' || c == '_') return 63;
    return -1;
  };
  std::vector<uint8_t> out;
  out.reserve(s.size() / 4 * 3);
  uint32_t acc = 0;
  int bits = 0;
  size_t pad = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    char c = s[i];
    if (c == '=') {
      ++pad;
      continue;
    }
    if (c == '\n' || c == '\r' || c == ' ' || c == '\t') continue;
    if (pad) throw DecodeError("base64: data after '=' padding at character " + std::to_string(i), i);
    int v = val(c);
    if (v < 0)
      throw DecodeError(std::string("base64: invalid character '") + c + "' at character " + std::to_string(i), i);
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<uint8_t>(acc >> bits));
    }
  }
  if (bits >= 6) throw DecodeError("base64: truncated data");
  return out;
}

DataUri parse_data_uri(std::string_view uri) {
  if (uri.rfind("data:", 0) != 0) throw DecodeError("not a data: URI");
  auto comma = uri.find(',');
  if (comma == std::string_view::npos) throw DecodeError("data: URI without ',' separating header and data");
  std::string_view header = uri.substr(5, comma - 5);
  std::string_view payload = uri.substr(comma + 1);
  DataUri d;
  bool b64 = false;
  if (header.size() >= 7 && header.substr(header.size() - 7) == ";base64") {
    b64 = true;
    header.remove_suffix(7);
  }
  auto semi = header.find(';');
  d.media_type = std::string(header.substr(0, semi));
  if (d.media_type.empty()) d.media_type = "text/plain";
  if (b64) {
    d.data = base64_decode(payload);
  } else {
    std::string s = percent_decode(payload);
    d.data.assign(s.begin(), s.end());
  }
  return d;
}

// ---------------------------------------------------------------------------
// PNG / JPEG

namespace {
bool is_png(const uint8_t* d, size_t n) { return n >= 8 && std::memcmp(d, "\x89PNG\r\n\x1a\n", 8) == 0; }
bool is_jpeg(const uint8_t* d, size_t n) { return n >= 3 && d[0] == 0xFF && d[1] == 0xD8 && d[2] == 0xFF; }

Image decode_png(const uint8_t* data, size_t size, const std::string& what) {
  png_image img;
  std::memset(&img, 0, sizeof img);
  img.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&img, data, size))
    throw DecodeError(what + ": invalid PNG (" + img.message + ")");
  img.format = PNG_FORMAT_RGBA;
  if (img.width == 0 || img.height == 0 || img.width > 65536 || img.height > 65536) {
    png_image_free(&img);
    throw DecodeError(what + ": PNG size " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                      " is out of range");
  }
  Image out;
  out.width = static_cast<int>(img.width);
  out.height = static_cast<int>(img.height);
  out.channels = 4;
  out.pixels.resize(PNG_IMAGE_SIZE(img));
  if (!png_image_finish_read(&img, nullptr, out.pixels.data(), 0, nullptr)) {
    std::string msg = img.message;
    png_image_free(&img);
    throw DecodeError(what + ": corrupt PNG (" + msg + ")");
  }
  return out;
}

struct JpegError {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

// Corrupt-data warnings (msg_level -1, e.g. "Premature end of JPEG file") are errors
// here: libjpeg would otherwise fill the missing rows with grey and succeed.
void jpeg_emit_message(j_common_ptr cinfo, int msg_level) {
  if (msg_level >= 0) return;
  auto* err = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

void jpeg_error_exit(j_common_ptr cinfo) {
  auto* err = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

// Returns false with err->message set on failure. No C++ objects with destructors live here.
bool decode_jpeg_raw(const uint8_t* data, size_t size, JpegError* err, jpeg_decompress_struct* cinfo,
                     std::vector<uint8_t>* pixels, int* w, int* h) {
  cinfo->err = jpeg_std_error(&err->mgr);
  err->mgr.error_exit = jpeg_error_exit;
  err->mgr.emit_message = jpeg_emit_message;
  if (setjmp(err->jump)) {
    jpeg_destroy_decompress(cinfo);
    return false;
  }
  jpeg_create_decompress(cinfo);
  jpeg_mem_src(cinfo, data, static_cast<unsigned long>(size));
  jpeg_read_header(cinfo, TRUE);
  cinfo->out_color_space = JCS_EXT_RGBA;
  jpeg_start_decompress(cinfo);
  *w = static_cast<int>(cinfo->output_width);
  *h = static_cast<int>(cinfo->output_height);
  if (*w <= 0 || *h <= 0 || *w > 65536 || *h > 65536) {
    std::snprintf(err->message, sizeof err->message, "size %dx%d out of range", *w, *h);
    jpeg_destroy_decompress(cinfo);
    return false;
  }
  pixels->resize(static_cast<size_t>(*w) * static_cast<size_t>(*h) * 4);
  while (cinfo->output_scanline < cinfo->output_height) {
    JSAMPROW row = pixels->data() + static_cast<size_t>(cinfo->output_scanline) * static_cast<size_t>(*w) * 4;
    jpeg_read_scanlines(cinfo, &row, 1);
  }
  jpeg_finish_decompress(cinfo);
  jpeg_destroy_decompress(cinfo);
  return true;
}

Image decode_jpeg(const uint8_t* data, size_t size, const std::string& what) {
  JpegError err;
  jpeg_decompress_struct cinfo;
  std::memset(&cinfo, 0, sizeof cinfo);
  Image out;
  if (!decode_jpeg_raw(data, size, &err, &cinfo, &out.pixels, &out.width, &out.height))
    throw DecodeError(what + ": corrupt JPEG (" + err.message + ")");
  out.channels = 4;
  return out;
}

bool encode_jpeg_raw(const Image& image, int quality, JpegError* err, jpeg_compress_struct* cinfo, unsigned char** buf,
                     unsigned long* len) {
  cinfo->err = jpeg_std_error(&err->mgr);
  err->mgr.error_exit = jpeg_error_exit;
  if (setjmp(err->jump)) {
    jpeg_destroy_compress(cinfo);
    return false;
  }
  jpeg_create_compress(cinfo);
  jpeg_mem_dest(cinfo, buf, len);
  cinfo->image_width = static_cast<JDIMENSION>(image.width);
  cinfo->image_height = static_cast<JDIMENSION>(image.height);
  cinfo->input_components = image.channels;
  cinfo->in_color_space = image.channels == 4 ? JCS_EXT_RGBA : image.channels == 3 ? JCS_RGB : JCS_GRAYSCALE;
  jpeg_set_defaults(cinfo);
  jpeg_set_quality(cinfo, quality, TRUE);
  jpeg_start_compress(cinfo, TRUE);
  while (cinfo->next_scanline < cinfo->image_height) {
    JSAMPROW row = const_cast<uint8_t*>(image.pixels.data()) +
                   static_cast<size_t>(cinfo->next_scanline) * static_cast<size_t>(image.width) * image.channels;
    jpeg_write_scanlines(cinfo, &row, 1);
  }
  jpeg_finish_compress(cinfo);
  jpeg_destroy_compress(cinfo);
  return true;
}

void check_image(const Image& image) {
  if (image.width <= 0 || image.height <= 0 || (image.channels != 1 && image.channels != 3 && image.channels != 4) ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height * image.channels)
    throw Error("image: inconsistent size (" + std::to_string(image.width) + "x" + std::to_string(image.height) + "x" +
                std::to_string(image.channels) + ", " + std::to_string(image.pixels.size()) + " bytes)");
}
}  // namespace

Image decode_image(const uint8_t* data, size_t size, const std::string& what) {
  if (is_png(data, size)) return decode_png(data, size, what);
  if (is_jpeg(data, size)) return decode_jpeg(data, size, what);
  throw DecodeError(what + ": not a PNG or JPEG image (unrecognized signature)");
}

std::vector<uint8_t> encode_png(const Image& image) {
  check_image(image);
  png_image img;
  std::memset(&img, 0, sizeof img);
  img.version = PNG_IMAGE_VERSION;
  img.width = static_cast<png_uint_32>(image.width);
  img.height = static_cast<png_uint_32>(image.height);
  img.format = image.channels == 4 ? PNG_FORMAT_RGBA : image.channels == 3 ? PNG_FORMAT_RGB : PNG_FORMAT_GRAY;
  png_alloc_size_t size = 0;
  if (!png_image_write_to_memory(&img, nullptr, &size, 0, image.pixels.data(), 0, nullptr))
    throw Error(std::string("PNG encoding failed: ") + img.message);
  std::vector<uint8_t> out(size);
  if (!png_image_write_to_memory(&img, out.data(), &size, 0, image.pixels.data(), 0, nullptr))
    throw Error(std::string("PNG encoding failed: ") + img.message);
  out.resize(size);
  return out;
}

std::vector<uint8_t> encode_jpeg(const Image& image, int quality) {
  check_image(image);
  JpegError err;
  jpeg_compress_struct cinfo;
  std::memset(&cinfo, 0, sizeof cinfo);
  unsigned char* buf = nullptr;
  unsigned long len = 0;
  bool ok = encode_jpeg_raw(image, quality, &err, &cinfo, &buf, &len);
  std::vector<uint8_t> out;
  if (ok) out.assign(buf, buf + len);
  std::free(buf);
  if (!ok) throw Error(std::string("JPEG encoding failed: ") + err.message);
  return out;
}

std::string make_data_uri(const Image& image, ImageFormat format, int jpeg_quality) {
  auto bytes = format == ImageFormat::Png ? encode_png(image) : encode_jpeg(image, jpeg_quality);
  return std::string(format == ImageFormat::Png ? "data:image/png;base64," : "data:image/jpeg;base64,") +
         base64_encode(bytes.data(), bytes.size());
}

// ---------------------------------------------------------------------------
// Loading

namespace {
std::mutex g_decoder_mutex;
VideoFrameDecoder g_decoder;

std::vector<uint8_t> read_file(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error("media file not found: " + path);
  auto size = fs::file_size(path, ec);
  if (ec) throw Error("cannot read media file " + path + ": " + ec.message());
  if (size > (uint64_t{1} << 31))
    throw Error("media file " + path + " is too large for an image (" + std::to_string(size) + " bytes)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open media file " + path);
  std::vector<uint8_t> data(size);
  in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(size));
  if (!in) throw Error("cannot read media file " + path);
  return data;
}
}  // namespace

void set_video_frame_decoder(VideoFrameDecoder decoder) {
  std::lock_guard lock(g_decoder_mutex);
  g_decoder = std::move(decoder);
}

bool has_video_frame_decoder() {
  std::lock_guard lock(g_decoder_mutex);
  return static_cast<bool>(g_decoder);
}

Image load_image(const MediaRef& ref, const std::string& base_dir) {
  if (ref.is_embedded()) {
    if (ref.is_video()) throw NotSupportedError("MediaRef: a data: URI cannot hold a video frame (pts_ns is set)");
    DataUri d = parse_data_uri(ref.uri);
    return decode_image(d.data.data(), d.data.size(), "data: URI (" + d.media_type + ")");
  }
  if (ref.is_cloud())
    throw NotSupportedError("MediaRef: remote URI '" + ref.uri +
                            "' is not fetched by d2e; download it and use a local path");
  MediaRef r = ref.resolved(base_dir);
  std::string path = r.local_path();
  if (r.is_video()) {
    VideoFrameDecoder dec;
    {
      std::lock_guard lock(g_decoder_mutex);
      dec = g_decoder;
    }
    if (!dec)
      throw NotSupportedError(
          "MediaRef: video frames (" + path + " at pts_ns " + std::to_string(*r.pts_ns) +
          ") are not yet supported: no video frame decoder is installed (the media library provides it)");
    return dec(path, *r.pts_ns);
  }
  auto data = read_file(path);
  return decode_image(data.data(), data.size(), path);
}

}  // namespace d2e::owa
