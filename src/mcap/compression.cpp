#include "mcap/compression.hpp"

#include "mcap/errors.hpp"

#include <lz4frame.h>
#include <zstd.h>

namespace d2e::mcap {

uint64_t max_plausible_uncompressed(std::string_view compression, uint64_t compressed) {
  if (compression.empty() || compression == "none") return compressed;
  if (compression == "lz4") return compressed * 256 + 4096;
  return compressed * 65536 + (1 << 20);
}

// ---------------------------------------------------------------- compressor

struct Compressor::Impl {
  ZSTD_CCtx* zstd = nullptr;
  ~Impl() {
    if (zstd) ZSTD_freeCCtx(zstd);
  }
};

Compressor::Compressor(Compression c, int level) : kind_(c), level_(level), impl_(std::make_unique<Impl>()) {
  if (c == Compression::Zstd) {
    impl_->zstd = ZSTD_createCCtx();
    if (!impl_->zstd) throw Error("cannot create zstd compression context");
  }
}
Compressor::~Compressor() = default;
Compressor::Compressor(Compressor&&) noexcept = default;
Compressor& Compressor::operator=(Compressor&&) noexcept = default;

ByteView Compressor::compress(ByteView in) {
  auto reserve = [this](size_t n) {
    if (n > capacity_) {
      buf_.reset(new uint8_t[n]);  // uninitialised: the compressor writes what it uses
      capacity_ = n;
    }
  };
  switch (kind_) {
    case Compression::None: return in;
    case Compression::Zstd: {
      reserve(ZSTD_compressBound(in.size()));
      size_t n = ZSTD_compressCCtx(impl_->zstd, buf_.get(), capacity_, in.data(), in.size(), level_);
      if (ZSTD_isError(n)) throw Error(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
      return ByteView(buf_.get(), n);
    }
    case Compression::Lz4: {
      LZ4F_preferences_t prefs{};
      prefs.frameInfo.contentSize = in.size();
      prefs.compressionLevel = level_;
      reserve(LZ4F_compressFrameBound(in.size(), &prefs));
      size_t n = LZ4F_compressFrame(buf_.get(), capacity_, in.data(), in.size(), &prefs);
      if (LZ4F_isError(n)) throw Error(std::string("lz4 compression failed: ") + LZ4F_getErrorName(n));
      return ByteView(buf_.get(), n);
    }
  }
  return in;
}

// -------------------------------------------------------------- decompressor

struct Decompressor::Impl {
  ZSTD_DCtx* zstd = nullptr;
  LZ4F_dctx* lz4 = nullptr;
  ~Impl() {
    if (zstd) ZSTD_freeDCtx(zstd);
    if (lz4) LZ4F_freeDecompressionContext(lz4);
  }
};

Decompressor::Decompressor() : impl_(std::make_unique<Impl>()) {}
Decompressor::~Decompressor() = default;
Decompressor::Decompressor(Decompressor&&) noexcept = default;
Decompressor& Decompressor::operator=(Decompressor&&) noexcept = default;

void Decompressor::decompress(std::string_view compression, ByteView in, uint64_t uncompressed_size, ByteBuffer& out) {
  // The caller has checked that uncompressed_size is plausible before calling.
  if (compression.empty() || compression == "none") {
    if (in.size() != uncompressed_size)
      throw Error("uncompressed chunk holds " + std::to_string(in.size()) + " bytes, header says " +
                  std::to_string(uncompressed_size));
    out.assign(in.begin(), in.end());
    return;
  }
  out.resize(uncompressed_size);
  if (compression == "zstd") {
    if (!impl_->zstd && !(impl_->zstd = ZSTD_createDCtx())) throw Error("cannot create zstd context");
    size_t n = ZSTD_decompressDCtx(impl_->zstd, out.data(), out.size(), in.data(), in.size());
    if (ZSTD_isError(n)) throw Error(std::string("zstd decompression failed: ") + ZSTD_getErrorName(n), {}, 0);
    if (n != uncompressed_size)
      throw Error("zstd data decompressed to " + std::to_string(n) + " bytes, chunk header says " +
                      std::to_string(uncompressed_size),
                  {}, 0);
    return;
  }
  if (compression == "lz4") {
    if (!impl_->lz4 && LZ4F_isError(LZ4F_createDecompressionContext(&impl_->lz4, LZ4F_VERSION)))
      throw Error("cannot create lz4 context");
    LZ4F_resetDecompressionContext(impl_->lz4);
    size_t src_pos = 0, dst_pos = 0;
    while (src_pos < in.size()) {
      size_t src_n = in.size() - src_pos, dst_n = out.size() - dst_pos;
      size_t hint = LZ4F_decompress(impl_->lz4, out.data() + dst_pos, &dst_n, in.data() + src_pos, &src_n, nullptr);
      if (LZ4F_isError(hint))
        throw Error(std::string("lz4 decompression failed: ") + LZ4F_getErrorName(hint), {}, src_pos);
      src_pos += src_n;
      dst_pos += dst_n;
      if (hint == 0) {
        if (src_pos < in.size()) continue;  // another frame may follow
        break;
      }
      if (src_n == 0 && dst_n == 0) {
        if (dst_pos == out.size())
          throw Error("lz4 data decompresses to more than the " + std::to_string(uncompressed_size) +
                          " bytes the chunk header says",
                      {}, src_pos);
        throw Error("lz4 data is truncated", {}, src_pos);
      }
    }
    if (dst_pos != uncompressed_size)
      throw Error("lz4 data decompressed to " + std::to_string(dst_pos) + " bytes, chunk header says " +
                      std::to_string(uncompressed_size),
                  {}, 0);
    return;
  }
  throw Error("unsupported chunk compression '" + std::string(compression) + "' (supported: none, zstd, lz4)");
}

}  // namespace d2e::mcap
