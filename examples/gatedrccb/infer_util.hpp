#pragma once
// The parts of `gatedrccb infer` (cmd_infer.cpp) that are not the network, as pure functions so that
// tests/cli_infer/ can check them: --size parsing, the pair list, output names, the stereo input reader (channel
// order and value range), padding/cropping to the network's multiple, and the KITTI 16-bit disparity encoding.
// Errors are gatedrccb::Error "infer: ..." naming the file or the option.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <gatedrccb/core/tensor.hpp>
#include <gatedrccb/data/plain_stereo.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/io/image.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/io/pfm.hpp>
#include <gatedrccb/ops/pad.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

namespace gatedrccb_cli::infer {

namespace gr = gatedrccb;

// The network's input sides must be multiples of this (CREStereo's 1/4, 1/8, 1/16 pyramid).
inline constexpr int64_t kMultiple = 8;

struct EvalSize {
  int64_t h = 0, w = 0;  // 0: not given (pad to kMultiple instead of resizing)
  bool given() const { return h > 0; }
};

// "HxW" (or "HXW"), both positive multiples of kMultiple; "" -> not given.
inline EvalSize parse_size(const std::string& s) {
  if (s.empty()) return {};
  const size_t x = s.find_first_of("xX");
  auto number = [&](const std::string& t, const char* what) {
    bool ok = !t.empty() && t.size() <= 9;
    for (char c : t) ok = ok && c >= '0' && c <= '9';
    if (!ok) gr::fail("infer", "--size '", s, "': the ", what, " '", t, "' is not a positive integer (expected HxW)");
    return int64_t(std::stoll(t));
  };
  if (x == std::string::npos) gr::fail("infer", "--size '", s, "': expected HxW, e.g. 384x1248");
  EvalSize e{number(s.substr(0, x), "height"), number(s.substr(x + 1), "width")};
  if (e.h <= 0 || e.w <= 0 || e.h % kMultiple != 0 || e.w % kMultiple != 0)
    gr::fail("infer", "--size ", e.h, "x", e.w, ": height and width must be positive multiples of ", kMultiple);
  return e;
}

// "dir/name.ext" -> "name" and its lower-cased ".ext" (data/plain_stereo.hpp's, one rule for both commands).
using gr::data::detail::file_stem;
using gr::data::detail::lower_extension;

struct InferPair {
  std::string left, right;
  int64_t line = 0;  // line of the list file (1-based); 0 for --left/--right
  std::string name;  // output name: the left file's stem, or "<line, 4 digits>_<stem>" when stems repeat
};

// Output names: the left file's stem; every pair whose stem another pair shares is named "%04d_<stem>" by its line
// in the list instead (Middlebury's */im0.png). A name that still repeats (a file literally named "0003_im0.png")
// is an error.
inline void assign_output_names(std::vector<InferPair>& pairs, const std::string& list_path = "") {
  std::map<std::string, int> count;
  for (const InferPair& p : pairs) ++count[file_stem(p.left)];
  std::map<std::string, int64_t> used;
  for (InferPair& p : pairs) {
    const std::string stem = file_stem(p.left);
    if (count[stem] > 1) {
      char buf[32];
      std::snprintf(buf, sizeof(buf), "%04lld_", static_cast<long long>(p.line));
      p.name = buf + stem;
    } else {
      p.name = stem;
    }
    const auto it = used.find(p.name);
    if (it != used.end())
      gr::fail("infer", list_path, ": lines ", it->second, " and ", p.line, " would both write outputs named '",
               p.name, "'; rename one of the files");
    used[p.name] = p.line;
  }
}

// The pairs of a list file's text: one "left right" pair per line, separated by spaces or tabs (paths cannot hold
// blanks); blank lines and lines whose first non-blank character is '#' are skipped; CR LF line ends are fine.
// Relative paths are relative to the list file's folder. Output names are assigned (assign_output_names).
inline std::vector<InferPair> parse_pair_list(const std::string& text, const std::string& list_path) {
  const size_t slash = list_path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "" : list_path.substr(0, slash + 1);
  auto resolve = [&](const std::string& p) { return p[0] == '/' || dir.empty() ? p : dir + p; };
  std::vector<InferPair> pairs;
  int64_t line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    std::vector<std::string> fields;
    std::string cur;
    for (char c : line) {
      if (c == ' ' || c == '\t' || c == '\r') {
        if (!cur.empty()) fields.push_back(cur), cur.clear();
      } else {
        cur += c;
      }
    }
    if (!cur.empty()) fields.push_back(cur);
    if (fields.empty() || fields[0][0] == '#') continue;
    if (fields.size() != 2)
      gr::fail("infer", list_path, ":", line_no, ": expected 'left right' (two paths), got ", fields.size(),
               fields.size() == 1 ? " field" : " fields");
    pairs.push_back({resolve(fields[0]), resolve(fields[1]), line_no, ""});
  }
  if (pairs.empty()) gr::fail("infer", list_path, ": the list holds no pairs");
  assign_output_names(pairs, list_path);
  return pairs;
}

inline std::vector<InferPair> read_pair_list(const std::string& path) {
  const std::vector<unsigned char> b = gr::io::read_file_bytes(path, "infer");
  return parse_pair_list(std::string(b.begin(), b.end()), path);
}

// A decoded image (C×H×W stored values, C in 1..4, 8- or 16-bit) -> 3×H×W BGR in 0..255 as the released weights
// expect (OpenCV's cv2.imread order): 16-bit values are scaled by 255/65535 (65535 -> 255, not truncated by
// >> 8); grey (and grey + alpha) is replicated to three channels; alpha is dropped; RGB becomes BGR.
inline gr::Tensor<float> image_to_bgr(const gr::Tensor<float>& img, int bit_depth, const std::string& path) {
  gr::check(img.defined() && img.dim() == 3 && img.size(0) >= 1 && img.size(0) <= 4, "infer", path,
            ": expected a 1- to 4-channel image, got ", img.defined() ? img.shape() : gr::Shape{});
  gr::check(bit_depth == 8 || bit_depth == 16, "infer", path, ": unsupported bit depth ", bit_depth);
  const int64_t c = img.size(0), h = img.size(1), w = img.size(2), hw = h * w;
  const std::vector<float> v = img.to_vector();
  const float scale = bit_depth == 16 ? float(255.0 / 65535.0) : 1.0f;
  gr::Tensor<float> out = gr::Tensor<float>::empty({3, h, w});
  float* o = out.data();
  for (int64_t k = 0; k < 3; ++k) {
    // BGR: output channel k reads RGB channel 2 - k; grey (c <= 2) reads channel 0.
    const int64_t src = c >= 3 ? 2 - k : 0;
    for (int64_t i = 0; i < hw; ++i) o[k * hw + i] = v[size_t(src * hw + i)] * scale;
  }
  return out;
}

// One stereo input as the network takes it, 3×H×W float:
//   .pfm: values as stored (no scaling); "PF" is RGB and becomes BGR, "Pf" (grey) is replicated;
//   .npy: 3×H×W, H×W×3 or 1×3×H×W, values and channel order UNCHANGED (meant to feed exactly the input another
//         implementation saw); a 3×H×3 array is taken as 3×H×W;
//   anything else: io::load_image (PNG, JPEG, TIFF by their magic bytes) through image_to_bgr.
// Non-finite values are refused, naming the file.
inline gr::Tensor<float> load_stereo_image(const std::string& path) {
  const std::string ext = lower_extension(path);
  gr::Tensor<float> out;
  if (ext == ".pfm") {
    out = image_to_bgr(gr::io::load_pfm<float>(path), 8, path);  // 8: values as stored (no 16-bit scaling)
  } else if (ext == ".npy") {
    gr::Tensor<float> t = gr::io::load_npy<float>(path);
    const gr::Shape s = t.shape();
    if (t.dim() == 4 && s[0] == 1 && s[1] == 3) t = gr::reshape(t, {3, s[2], s[3]});
    if (t.dim() == 3 && t.size(0) == 3)
      out = t.contiguous();
    else if (t.dim() == 3 && t.size(2) == 3)
      out = gr::permute(t, {2, 0, 1}).contiguous();
    else
      gr::fail("infer", path, ": expected a 3×H×W, H×W×3 or 1×3×H×W array, got ", s);
  } else {
    const gr::Tensor<float> img = gr::io::load_image<float>(path);  // its errors name the file
    out = image_to_bgr(img, gr::io::image_info(path).bit_depth, path);
  }
  gr::check(out.size(1) > 0 && out.size(2) > 0, "infer", path, ": the image is empty (", out.shape(), ")");
  const float* p = out.data();
  for (int64_t i = 0; i < out.numel(); ++i)
    if (!std::isfinite(p[i])) gr::fail("infer", path, ": element ", i, " of the input is not finite (", p[i], ")");
  return out;
}

// N×C×H×W -> N×C×H'×W' with H', W' the next multiples of `multiple`, padded at the bottom and right by repeating
// the last row and column (PadMode::Replicate); unchanged when already a multiple.
inline gr::Tensor<float> pad_to_multiple(const gr::Tensor<float>& x, int64_t multiple = kMultiple) {
  gr::check(x.defined() && x.dim() == 4, "infer", "pad_to_multiple expects N×C×H×W, got ",
            x.defined() ? x.shape() : gr::Shape{});
  const int64_t h = x.size(2), w = x.size(3);
  const int64_t ph = (multiple - h % multiple) % multiple, pw = (multiple - w % multiple) % multiple;
  if (ph == 0 && pw == 0) return x;
  return gr::pad(x, {0, pw, 0, ph}, gr::PadMode::Replicate);
}

// The top-left h×w of the last two dims (undoing pad_to_multiple), contiguous.
inline gr::Tensor<float> crop_top_left(const gr::Tensor<float>& x, int64_t h, int64_t w) {
  gr::check(x.defined() && x.dim() >= 2 && h <= x.size(-2) && w <= x.size(-1) && h > 0 && w > 0, "infer",
            "crop_top_left: cannot crop ", x.defined() ? x.shape() : gr::Shape{}, " to ", h, "x", w);
  return gr::narrow(gr::narrow(x, x.dim() - 2, 0, h), x.dim() - 1, 0, w).contiguous();
}

// KITTI's 16-bit disparity PNG values: round(d · 256) clipped to 0..65535 (d >= 255.996 saturates); 0 (KITTI's
// "no value") where d is negative, zero, NaN or infinite. H×W or 1×H×W -> 1×H×W of integers, for io::save_png16.
inline gr::Tensor<float> kitti_disparity_png(const gr::Tensor<float>& disp) {
  gr::check(disp.defined() && (disp.dim() == 2 || (disp.dim() == 3 && disp.size(0) == 1)), "infer",
            "kitti_disparity_png expects H×W or 1×H×W, got ", disp.defined() ? disp.shape() : gr::Shape{});
  const int64_t h = disp.size(-2), w = disp.size(-1);
  std::vector<float> v = disp.to_vector();
  for (float& d : v) d = std::isfinite(d) && d > 0 ? float(std::min(65535.0, std::round(double(d) * 256.0))) : 0.0f;
  return gr::Tensor<float>::from_vector({1, h, w}, v);
}

}  // namespace gatedrccb_cli::infer
