#pragma once
// Image files as C×H×W tensors (docs/API.md, "Files"): load_image<T>(path) reads 8- and 16-bit PNG and JPEG through stb
// and 8/16-bit TIFF through libtiff (the Gated Stereo raw frames, docs/GATED.md); save_png8 through stb,
// save_png16 through libpng (stb cannot write 16 bits), save_tiff16 through libtiff.
//
// Values are the stored integers, unscaled: 0..255 for 8-bit files, 0..65535 for 16-bit ones (a 10-bit gated
// frame reads as 0..1023, a KITTI depth PNG as metres×256). Writers round to nearest and clip to the format's
// range; NaN is rejected. A tensor to write is C×H×W with C ∈ {1, 2, 3, 4} (gray, gray+alpha, RGB, RGBA) or H×W.
// Every reader validates the header (size, channels, bit depth) before allocating and throws gatedrccb::Error
// "<function>: <path>: <what is wrong>"; every writer writes atomically (io/atomic_file.hpp).
#include <algorithm>
#include <atomic>
#include <csetjmp>
#include <cmath>
#include <cstring>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include <png.h>
#include <stb_image.h>
#include <stb_image_write.h>
#include <tiffio.h>
#include <zlib.h>

#include "../core/tensor.hpp"
#include "atomic_file.hpp"

namespace gatedrccb::io {

// Largest side a reader accepts (a guard against absurd headers; 8 MP RCCB frames are 3840×2160).
inline constexpr int64_t kMaxImageSide = 1 << 15;
inline constexpr int64_t kMaxImageSamples = int64_t(1) << 27;  // 134 M samples (e.g. 8192×4096×4)

struct ImageInfo {
  int64_t width = 0, height = 0, channels = 0;
  int bit_depth = 8;  // 8 or 16
};

namespace detail {

enum class ImageFormat { png, jpeg, tiff, unknown };

inline ImageFormat sniff_format(const std::vector<unsigned char>& b) {
  if (b.size() >= 8 && b[0] == 0x89 && b[1] == 'P' && b[2] == 'N' && b[3] == 'G') return ImageFormat::png;
  if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) return ImageFormat::jpeg;
  if (b.size() >= 4 && ((b[0] == 'I' && b[1] == 'I' && b[2] == 42 && b[3] == 0) ||
                        (b[0] == 'M' && b[1] == 'M' && b[2] == 0 && b[3] == 42)))
    return ImageFormat::tiff;
  return ImageFormat::unknown;
}

// Interleaved H×W×C samples -> C×H×W tensor.
template <class T, class S>
Tensor<T> planar_from_interleaved(const S* src, int64_t h, int64_t w, int64_t c) {
  Tensor<T> out = Tensor<T>::empty({c, h, w});
  T* o = out.data();
  const int64_t hw = h * w;
  for (int64_t p = 0; p < hw; ++p)
    for (int64_t k = 0; k < c; ++k) o[k * hw + p] = T(src[p * c + k]);
  return out;
}

// C×H×W (or H×W) tensor -> interleaved samples rounded and clipped to [0, maxval].
template <class S, class T>
std::vector<S> interleaved_from_planar(const Tensor<T>& img, const std::string& path, const char* op,
                                       int64_t& h, int64_t& w, int64_t& c, double maxval) {
  check(img.defined(), op, path, ": undefined tensor");
  check(img.dim() == 2 || img.dim() == 3, op, path, ": expected a C×H×W or H×W tensor, got ", img.shape());
  c = img.dim() == 3 ? img.size(0) : 1;
  h = img.size(img.dim() - 2);
  w = img.size(img.dim() - 1);
  check(c >= 1 && c <= 4, op, path, ": expected 1 to 4 channels, got ", img.shape());
  check(h >= 1 && w >= 1 && h <= kMaxImageSide && w <= kMaxImageSide, op, path, ": bad image size ", img.shape());
  const std::vector<T> v = img.to_vector();
  std::vector<S> out(size_t(h * w * c));
  const int64_t hw = h * w;
  for (int64_t k = 0; k < c; ++k)
    for (int64_t p = 0; p < hw; ++p) {
      const double x = double(v[size_t(k * hw + p)]);
      if (std::isnan(x)) fail(op, path, ": NaN in the image (channel ", k, ", pixel ", p, ")");
      const double r = std::nearbyint(std::min(std::max(x, 0.0), maxval));
      out[size_t(p * c + k)] = S(r);
    }
  return out;
}

inline void check_dims(const char* op, const std::string& path, int64_t w, int64_t h, int64_t c) {
  check(w >= 1 && h >= 1 && w <= kMaxImageSide && h <= kMaxImageSide, op, path, ": bad image size ", w, "x", h);
  check(c >= 1 && c <= 4, op, path, ": unsupported channel count ", c);
  // The decoders allocate from the header alone: refuse what no camera here produces (8 MP × 4 × 16 bit = 64 MiB).
  check(w * h * c <= kMaxImageSamples, op, path, ": image of ", w, "x", h, "x", c, " samples exceeds the limit of ",
        kMaxImageSamples);
}

// The system's stb inflater reads zero bits past the end of the data, so a 22-byte IDAT that never ends its
// deflate stream made it decode until it asked for 1 GiB (found by fuzz_image). Before stb runs, inflate the IDAT
// chunks with zlib, discarding the output, and require the stream to end within the file and within what w×h×c
// samples of at most 16 bits can occupy (×2 + 4 KiB for Adam7's extra filter bytes).
inline void png_check_deflate(const std::vector<unsigned char>& b, const std::string& path, int64_t w, int64_t h,
                              int64_t c, const char* op) {
  const uint64_t cap = 2 * uint64_t(h) * uint64_t(2 * w * c + 1) + 4096;
  z_stream zs{};
  if (inflateInit(&zs) != Z_OK) fail(op, path, ": zlib initialisation failed");
  struct End {
    z_stream* z;
    ~End() { inflateEnd(z); }
  } end{&zs};
  unsigned char sink[16384];
  bool done = false;
  for (size_t pos = 8; !done && pos + 8 <= b.size();) {
    const uint64_t len = (uint64_t(b[pos]) << 24) | (uint64_t(b[pos + 1]) << 16) | (uint64_t(b[pos + 2]) << 8) | b[pos + 3];
    if (len > b.size() - pos - 8) break;
    if (std::memcmp(&b[pos + 4], "IDAT", 4) == 0) {
      zs.next_in = const_cast<unsigned char*>(&b[pos + 8]);
      zs.avail_in = uInt(len);
      while (!done && zs.avail_in > 0) {
        zs.next_out = sink, zs.avail_out = sizeof(sink);
        const int r = inflate(&zs, Z_NO_FLUSH);
        if (r == Z_STREAM_END) done = true;
        else if (r != Z_OK && r != Z_BUF_ERROR) fail(op, path, ": corrupt PNG image data (zlib: ", zs.msg ? zs.msg : "error", ")");
        if (zs.total_out > cap) fail(op, path, ": PNG image data inflates beyond ", cap, " bytes for ", w, "x", h, "x", c);
        if (r == Z_BUF_ERROR && zs.avail_in > 0 && zs.avail_out > 0) break;
      }
    }
    pos += 12 + len;
  }
  if (!done) fail(op, path, ": truncated or corrupt PNG image data (the deflate stream does not end)");
}

template <class T>
Tensor<T> decode_stb(const std::vector<unsigned char>& bytes, const std::string& path) {
  const char* op = "load_image";
  check(bytes.size() < size_t(INT32_MAX), op, path, ": file too large");
  const int len = int(bytes.size());
  int w = 0, h = 0, c = 0;
  if (!stbi_info_from_memory(bytes.data(), len, &w, &h, &c))
    fail(op, path, ": corrupt or unsupported image (", stbi_failure_reason(), ")");
  check_dims(op, path, w, h, c);
  if (bytes[0] == 0x89) png_check_deflate(bytes, path, w, h, c, op);
  int w2 = 0, h2 = 0, c2 = 0;
  if (stbi_is_16_bit_from_memory(bytes.data(), len)) {
    stbi_us* px = stbi_load_16_from_memory(bytes.data(), len, &w2, &h2, &c2, 0);
    if (!px) fail(op, path, ": corrupt or truncated image (", stbi_failure_reason(), ")");
    Tensor<T> out = planar_from_interleaved<T>(px, h2, w2, c2);
    stbi_image_free(px);
    return out;
  }
  stbi_uc* px = stbi_load_from_memory(bytes.data(), len, &w2, &h2, &c2, 0);
  if (!px) fail(op, path, ": corrupt or truncated image (", stbi_failure_reason(), ")");
  Tensor<T> out = planar_from_interleaved<T>(px, h2, w2, c2);
  stbi_image_free(px);
  return out;
}

// libtiff reports through handlers; collect the first message so the exception can name it.
inline int tiff_error_handler(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
  auto* msg = static_cast<std::string*>(user);
  if (msg->empty()) {
    char buf[512];
    std::vsnprintf(buf, sizeof(buf), fmt, ap);
    *msg = std::string(module ? module : "libtiff") + ": " + buf;
  }
  return 1;  // handled: libtiff prints nothing
}
inline int tiff_warning_handler(TIFF*, void*, const char*, const char*, va_list) { return 1; }

inline TIFF* tiff_open(const std::string& path, const char* mode, std::string* msg) {
#if defined(TIFFLIB_VERSION) && TIFFLIB_VERSION >= 20221213
  TIFFOpenOptions* opts = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(opts, &tiff_error_handler, msg);
  TIFFOpenOptionsSetWarningHandlerExtR(opts, &tiff_warning_handler, nullptr);
  TIFF* t = TIFFOpenExt(path.c_str(), mode, opts);
  TIFFOpenOptionsFree(opts);
  return t;
#else
  (void)msg;
  return TIFFOpen(path.c_str(), mode);
#endif
}

template <class T>
Tensor<T> decode_tiff(const std::string& path) {
  const char* op = "load_image";
  std::string msg;
  TIFF* t = tiff_open(path, "r", &msg);
  if (!t) fail(op, path, ": cannot read TIFF (", msg, ")");
  struct Closer {
    TIFF* t;
    ~Closer() { TIFFClose(t); }
  } closer{t};
  uint32_t w = 0, h = 0;
  uint16_t spp = 1, bps = 8, planar = PLANARCONFIG_CONTIG, fmt = SAMPLEFORMAT_UINT;
  if (!TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &w) || !TIFFGetField(t, TIFFTAG_IMAGELENGTH, &h))
    fail(op, path, ": TIFF without image size (", msg, ")");
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &spp);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bps);
  TIFFGetFieldDefaulted(t, TIFFTAG_PLANARCONFIG, &planar);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &fmt);
  check_dims(op, path, w, h, spp);
  check(bps == 8 || bps == 16, op, path, ": unsupported TIFF bit depth ", bps, " (expected 8 or 16)");
  check(fmt == SAMPLEFORMAT_UINT, op, path, ": unsupported TIFF sample format ", fmt, " (expected unsigned)");
  check(planar == PLANARCONFIG_CONTIG || spp == 1, op, path, ": planar-separate TIFF is not supported");
  const tmsize_t line = TIFFScanlineSize(t);
  const int64_t want = int64_t(w) * spp * (bps / 8);
  check(line >= want, op, path, ": inconsistent TIFF scanline size ", int64_t(line), " < ", want);
  std::vector<unsigned char> row(static_cast<size_t>(line));
  // Rows are collected before the tensor is allocated: a 130-byte TIFF claiming 32768×4096 samples made the
  // reader ask for 512 MiB up front (a hand-made input run through fuzz_image). The buffer now grows only with rows libtiff actually decoded.
  std::vector<unsigned char> raw;
  for (uint32_t y = 0; y < h; ++y) {
    if (TIFFReadScanline(t, row.data(), y, 0) < 0) fail(op, path, ": corrupt or truncated TIFF at row ", y, " (", msg, ")");
    raw.insert(raw.end(), row.begin(), row.begin() + want);
  }
  Tensor<T> out = Tensor<T>::empty({int64_t(spp), int64_t(h), int64_t(w)});
  T* o = out.data();
  const int64_t hw = int64_t(h) * w;
  for (uint32_t y = 0; y < h; ++y) {
    const unsigned char* r = raw.data() + size_t(y) * size_t(want);
    for (uint32_t x = 0; x < w; ++x)
      for (uint16_t k = 0; k < spp; ++k) {
        const size_t i = size_t(x) * spp + k;
        double v;
        if (bps == 8) {
          v = r[i];
        } else {
          uint16_t s;
          std::memcpy(&s, r + 2 * i, 2);  // libtiff already swapped to host order
          v = s;
        }
        o[k * hw + int64_t(y) * w + x] = T(v);
      }
  }
  return out;
}

inline void png_write_to_vector(png_structp png, png_bytep data, png_size_t n) {
  auto* v = static_cast<std::vector<unsigned char>*>(png_get_io_ptr(png));
  v->insert(v->end(), data, data + n);
}
inline void png_flush_noop(png_structp) {}

// Encodes big-endian 16-bit rows into `out`; returns false on a libpng error. Only trivially destructible locals
// live in this frame, so libpng's longjmp is safe.
inline bool encode_png16(std::vector<unsigned char>* out, const unsigned char* be_rows, uint32_t w, uint32_t h, int c) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  const int ct = c == 1 ? PNG_COLOR_TYPE_GRAY : c == 2 ? PNG_COLOR_TYPE_GRAY_ALPHA : c == 3 ? PNG_COLOR_TYPE_RGB
                                                                                            : PNG_COLOR_TYPE_RGBA;
  png_set_write_fn(png, out, &png_write_to_vector, &png_flush_noop);
  png_set_IHDR(png, info, w, h, 16, ct, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 6);
  png_write_info(png, info);
  const size_t stride = size_t(w) * size_t(c) * 2;
  for (uint32_t y = 0; y < h; ++y) png_write_row(png, const_cast<png_bytep>(be_rows + y * stride));
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return true;
}

inline void stb_write_to_vector(void* ctx, void* data, int n) {
  auto* v = static_cast<std::vector<unsigned char>*>(ctx);
  auto* p = static_cast<unsigned char*>(data);
  v->insert(v->end(), p, p + n);
}

}  // namespace detail

// Header-only facts of an image file (PNG/JPEG via stb, TIFF via libtiff) without decoding the pixels.
inline ImageInfo image_info(const std::string& path) {
  const char* op = "image_info";
  std::vector<unsigned char> bytes = read_file_bytes(path, op);
  const auto fmt = detail::sniff_format(bytes);
  ImageInfo info;
  if (fmt == detail::ImageFormat::tiff) {
    Tensor<float> t = detail::decode_tiff<float>(path);
    info.channels = t.size(0), info.height = t.size(1), info.width = t.size(2);
    std::string msg;
    TIFF* tf = detail::tiff_open(path, "r", &msg);
    uint16_t bps = 8;
    if (tf) {
      TIFFGetFieldDefaulted(tf, TIFFTAG_BITSPERSAMPLE, &bps);
      TIFFClose(tf);
    }
    info.bit_depth = bps;
    return info;
  }
  check(fmt != detail::ImageFormat::unknown, op, path, ": not a PNG, JPEG or TIFF file");
  int w = 0, h = 0, c = 0;
  if (!stbi_info_from_memory(bytes.data(), int(bytes.size()), &w, &h, &c))
    fail(op, path, ": corrupt or unsupported image (", stbi_failure_reason(), ")");
  info.width = w, info.height = h, info.channels = c;
  info.bit_depth = stbi_is_16_bit_from_memory(bytes.data(), int(bytes.size())) ? 16 : 8;
  return info;
}

// C×H×W tensor of the stored sample values (see the file comment). Format chosen by the file's magic bytes.
template <class T>
Tensor<T> load_image(const std::string& path) {
  std::vector<unsigned char> bytes = read_file_bytes(path, "load_image");
  switch (detail::sniff_format(bytes)) {
    case detail::ImageFormat::png:
    case detail::ImageFormat::jpeg: return detail::decode_stb<T>(bytes, path);
    case detail::ImageFormat::tiff: return detail::decode_tiff<T>(path);
    default: break;
  }
  fail("load_image", path, ": not a PNG, JPEG or TIFF file (", bytes.size(), " bytes)");
}

// 8-bit PNG; values 0..255 (rounded, clipped).
template <class T>
void save_png8(const std::string& path, const Tensor<T>& img) {
  const char* op = "save_png8";
  int64_t h, w, c;
  std::vector<unsigned char> px = detail::interleaved_from_planar<unsigned char>(img, path, op, h, w, c, 255.0);
  std::vector<unsigned char> buf;
  if (!stbi_write_png_to_func(&detail::stb_write_to_vector, &buf, int(w), int(h), int(c), px.data(), int(w * c)))
    fail(op, path, ": PNG encoding failed");
  write_file_atomic(path, buf.data(), buf.size(), op);
}

// 16-bit PNG; values 0..65535 (rounded, clipped). 10-bit gated data and depth×256 go here.
template <class T>
void save_png16(const std::string& path, const Tensor<T>& img) {
  const char* op = "save_png16";
  int64_t h, w, c;
  std::vector<uint16_t> px = detail::interleaved_from_planar<uint16_t>(img, path, op, h, w, c, 65535.0);
  std::vector<unsigned char> be(px.size() * 2);
  for (size_t i = 0; i < px.size(); ++i) {
    be[2 * i] = (unsigned char)(px[i] >> 8);
    be[2 * i + 1] = (unsigned char)(px[i] & 0xFF);
  }
  std::vector<unsigned char> buf;
  if (!detail::encode_png16(&buf, be.data(), uint32_t(w), uint32_t(h), int(c))) fail(op, path, ": PNG encoding failed");
  write_file_atomic(path, buf.data(), buf.size(), op);
}

// 16-bit unsigned TIFF (the Gated Stereo raw layout; tests write such frames for the readers).
template <class T>
void save_tiff16(const std::string& path, const Tensor<T>& img) {
  const char* op = "save_tiff16";
  int64_t h, w, c;
  std::vector<uint16_t> px = detail::interleaved_from_planar<uint16_t>(img, path, op, h, w, c, 65535.0);
  static std::atomic<uint64_t> counter{0};
  const std::string tmp = path + ".tmp-tiff-" + std::to_string(counter.fetch_add(1));
  std::string msg;
  TIFF* t = detail::tiff_open(tmp, "w", &msg);
  if (!t) fail(op, path, ": cannot create ", tmp, " (", msg, ")");
  TIFFSetField(t, TIFFTAG_IMAGEWIDTH, uint32_t(w));
  TIFFSetField(t, TIFFTAG_IMAGELENGTH, uint32_t(h));
  TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, uint16_t(c));
  TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, uint16_t(16));
  TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, uint16_t(SAMPLEFORMAT_UINT));
  TIFFSetField(t, TIFFTAG_PLANARCONFIG, uint16_t(PLANARCONFIG_CONTIG));
  TIFFSetField(t, TIFFTAG_PHOTOMETRIC, uint16_t(c >= 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK));
  TIFFSetField(t, TIFFTAG_COMPRESSION, uint16_t(COMPRESSION_NONE));
  TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, uint32_t(h));
  bool ok = true;
  for (int64_t y = 0; y < h && ok; ++y) ok = TIFFWriteScanline(t, px.data() + y * w * c, uint32_t(y), 0) >= 0;
  TIFFClose(t);
  if (!ok) {
    std::remove(tmp.c_str());
    fail(op, path, ": TIFF write failed (", msg, ")");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    fail(op, path, ": cannot rename temporary file into place");
  }
}

}  // namespace gatedrccb::io
