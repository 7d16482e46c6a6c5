#pragma once
// Plain stereo data (an RGB pair and a disparity map per frame: KITTI 2012/2015, Middlebury, Scene Flow, ETH3D,
// converted to one of the two forms below), for fine-tuning and evaluating CREStereo; documented in docs/EVAL.md,
// "Plain stereo data and disparity metrics". Two forms of a dataset, told apart by what `path` is:
//  (a) a list file: one frame per line, "left right [disparity]" separated by spaces or tabs (so a path cannot
//      contain either); relative paths are relative to the list file's folder, absolute ones are kept; empty lines
//      and lines whose first non-blank character is '#' are skipped; the disparity column may be left out (test
//      data). Frames keep the file's order.
//  (b) a folder with left/, right/ and optionally disp/: files match by stem (left/000001.png, right/000001.jpg,
//      disp/000001.pfm); frames sorted by id (byte order of the stems). Only files with an image extension count
//      (left/ and right/: .png, .jpg, .jpeg, .tif, .tiff; disp/: .pfm, .png; any case); hidden files, folders and
//      other files are ignored. Two files of one stem in one folder are an error (which one is meant?), so is a
//      left stem without its right image or, when disp/ exists, without its disparity. Files in right/ or disp/
//      without a left image are ignored.
// A frame's id (its prediction's file name, Sample::ids) is the left file's name without its extension. In a list,
// two frames may share an id (Scene Flow's lists repeat 0006.png in many folders): training does not care;
// `gatedrccb eval` refuses such a list, since their predictions would be one file.
//
// File formats:
//  - images: whatever io::load_image reads (8- or 16-bit PNG, JPEG, 8- or 16-bit TIFF); values divided by 255 or
//    65535 (by the file's bit depth) into [0, 1]; one channel (gray) and gray+alpha are replicated to R, G, B,
//    an alpha channel is dropped. Left and right must have the same H×W (the channel counts may differ).
//  - disparity [px] of the left view, H×W of the left image:
//      .pfm  one channel ("Pf"), float32, the Middlebury / Scene Flow format. PFM stores its rows bottom to top;
//            io::load_pfm already flips them, so row 0 of the tensor is the image's top row. Middlebury marks
//            unknown disparities with +inf.
//      .png  16-bit one-channel KITTI PNG: disparity = value / 256, 0 = no ground truth.
//    A pixel's disparity is valid when it is finite and > 0 (PNG: value > 0). Every invalid pixel (0, negative,
//    inf, NaN) is stored as 0 in disparity_left, so no non-finite value reaches a loss or a metric.
// Errors are gatedrccb::Error: "list_plain_stereo: ..." naming the list line or the folder and the stem,
// "read_plain_stereo: frame '<id>': ..." naming the files and shapes (a reader's own error, e.g. a truncated PNG
// or PFM, is kept after it: "read_plain_stereo: frame '000001': load_pfm: '<path>': ..."),
// "load_disparity: <path>: ...".
#include <dirent.h>
#include <sys/stat.h>

#include <cctype>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "../core/tensor.hpp"
#include "../io/atomic_file.hpp"
#include "../io/image.hpp"
#include "../io/pfm.hpp"
#include "dataset.hpp"
#include "sample.hpp"

namespace gatedrccb::data {

struct PlainStereoEntry {
  std::string id;         // the left file's stem
  std::string left;       // paths as they are opened (joined with the list's folder or the dataset folder)
  std::string right;      // empty: no right image (image_right stays undefined)
  std::string disparity;  // empty: no ground truth (disparity_left / disparity_valid stay undefined)
};

namespace detail {

inline bool plain_is_dir(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

// The file name's extension with its dot, lower-cased ("" without one); a leading dot (".hidden") is no extension.
inline std::string lower_extension(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const size_t base = slash == std::string::npos ? 0 : slash + 1;
  const size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || dot <= base) return "";
  std::string e = path.substr(dot);
  for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

// The file name without its folder and extension: ".../left/000001.png" -> "000001".
inline std::string file_stem(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  const std::string name = slash == std::string::npos ? path : path.substr(slash + 1);
  const size_t dot = name.find_last_of('.');
  return dot == std::string::npos || dot == 0 ? name : name.substr(0, dot);
}

inline bool has_extension(const std::string& name, const std::vector<const char*>& exts) {
  const std::string e = lower_extension(name);
  for (const char* x : exts)
    if (e == x) return true;
  return false;
}

inline const std::vector<const char*>& plain_image_extensions() {
  static const std::vector<const char*> e = {".png", ".jpg", ".jpeg", ".tif", ".tiff"};
  return e;
}
inline const std::vector<const char*>& plain_disparity_extensions() {
  static const std::vector<const char*> e = {".pfm", ".png"};
  return e;
}

// stem -> file name of the regular, non-hidden files in `dir` with one of `exts` (std::map: sorted by stem).
inline std::map<std::string, std::string> files_by_stem(const std::string& dir, const std::vector<const char*>& exts,
                                                       const char* op) {
  DIR* d = ::opendir(dir.c_str());
  if (!d) fail(op, dir, ": cannot open folder");
  std::map<std::string, std::string> out;
  std::string clash;
  while (dirent* e = ::readdir(d)) {
    const std::string n = e->d_name;
    if (n.empty() || n[0] == '.' || !has_extension(n, exts) || !io::file_exists(dir + "/" + n)) continue;
    const auto ins = out.emplace(file_stem(n), n);
    if (!ins.second && clash.empty()) clash = ins.first->second + "' and '" + n;
  }
  ::closedir(d);
  if (!clash.empty()) fail(op, dir, ": two files of one frame, '", clash, "' (keep one)");
  return out;
}

// The list file form: see the file comment.
inline std::vector<PlainStereoEntry> read_plain_stereo_list(const std::string& path) {
  const char* op = "list_plain_stereo";
  const size_t slash = path.find_last_of('/');
  const std::string folder = slash == std::string::npos ? "." : path.substr(0, slash);
  auto resolve = [&](const std::string& p) { return !p.empty() && p[0] == '/' ? p : folder + "/" + p; };
  const std::vector<unsigned char> bytes = io::read_file_bytes(path, op);
  std::vector<PlainStereoEntry> out;
  size_t pos = 0;
  for (int64_t line_no = 1; pos < bytes.size(); ++line_no) {
    size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    // Fields: runs of characters other than space, tab and CR (a CR LF line end leaves a CR before the LF).
    std::vector<std::string> fields;
    std::string cur;
    for (size_t i = pos; i <= end; ++i) {
      const char c = i < end ? char(bytes[i]) : ' ';
      if (c == ' ' || c == '\t' || c == '\r') {
        if (!cur.empty()) fields.push_back(cur), cur.clear();
      } else {
        cur += c;
      }
    }
    pos = end + 1;
    if (fields.empty() || fields[0][0] == '#') continue;
    if (fields.size() != 2 && fields.size() != 3)
      fail(op, path, ":", line_no, ": expected 'left right [disparity]', got ", fields.size(),
           fields.size() == 1 ? " field" : " fields");
    PlainStereoEntry e{file_stem(fields[0]), resolve(fields[0]), resolve(fields[1]),
                       fields.size() == 3 ? resolve(fields[2]) : std::string()};
    const char* what[3] = {"left image", "right image", "disparity"};
    const std::string* files[3] = {&e.left, &e.right, &e.disparity};
    for (int k = 0; k < 3; ++k)
      if (!files[k]->empty() && !io::file_exists(*files[k]))
        fail(op, path, ":", line_no, ": the ", what[k], " '", *files[k], "' does not exist");
    out.push_back(std::move(e));
  }
  if (out.empty()) fail(op, path, ": the list has no frames");
  return out;
}

// The folder form: see the file comment.
inline std::vector<PlainStereoEntry> read_plain_stereo_folder(const std::string& root) {
  const char* op = "list_plain_stereo";
  const std::string ld = root + "/left", rd = root + "/right", dd = root + "/disp";
  if (!plain_is_dir(rd)) fail(op, root, ": has left/ but no right/ folder (", rd, ")");
  const auto lefts = files_by_stem(ld, plain_image_extensions(), op);
  if (lefts.empty()) fail(op, ld, ": no images (.png, .jpg, .jpeg, .tif, .tiff)");
  const auto rights = files_by_stem(rd, plain_image_extensions(), op);
  const bool with_disp = plain_is_dir(dd);
  std::map<std::string, std::string> disps;
  if (with_disp) disps = files_by_stem(dd, plain_disparity_extensions(), op);
  std::vector<PlainStereoEntry> out;
  for (const auto& [stem, name] : lefts) {
    const auto r = rights.find(stem);
    if (r == rights.end()) fail(op, "frame '", stem, "' (", ld, "/", name, ") has no right image in ", rd);
    PlainStereoEntry e{stem, ld + "/" + name, rd + "/" + r->second, ""};
    if (with_disp) {
      const auto d = disps.find(stem);
      if (d == disps.end())
        fail(op, "frame '", stem, "' (", ld, "/", name, ") has no disparity in ", dd, " (", stem, ".pfm or ", stem,
             ".png)");
      e.disparity = dd + "/" + d->second;
    }
    out.push_back(std::move(e));
  }
  return out;
}

// An image as 3×H×W in [0, 1] (see the file comment).
inline Tensor<float> load_plain_rgb(const std::string& path) {
  const char* op = "load_image";
  const io::ImageInfo info = io::image_info(path);  // the bit depth decides the scale
  if (info.bit_depth != 8 && info.bit_depth != 16)
    fail(op, path, ": expected 8- or 16-bit samples, got ", info.bit_depth);
  const Tensor<float> t = io::load_image<float>(path);
  const int64_t c = t.size(0), h = t.size(1), w = t.size(2), hw = h * w;
  const float scale = info.bit_depth == 16 ? 1.f / 65535.f : 1.f / 255.f;
  Tensor<float> out = Tensor<float>::empty({3, h, w});
  const float* p = t.data();
  float* q = out.data();
  // Channels 0, 1, 2 for RGB(A); channel 0 three times for gray (c = 1) and gray+alpha (c = 2).
  for (int64_t k = 0; k < 3; ++k) {
    const float* src = p + (c >= 3 ? k : 0) * hw;
    for (int64_t i = 0; i < hw; ++i) q[k * hw + i] = src[i] * scale;
  }
  return out;
}

}  // namespace detail

// A disparity file as 1×H×W pixels, its values as stored: .pfm ("Pf", rows flipped to top-to-bottom, inf/NaN kept)
// or a 16-bit one-channel KITTI .png divided by 256 (0 kept as 0). read_plain_stereo derives the validity from it;
// `gatedrccb eval` reads .pfm/.png predictions with it.
inline Tensor<float> load_disparity(const std::string& path) {
  const char* op = "load_disparity";
  const std::string ext = detail::lower_extension(path);
  if (ext == ".pfm") {
    Tensor<float> t = io::load_pfm<float>(path);
    if (t.size(0) != 1) fail(op, path, ": expected a one-channel PFM ('Pf') disparity, got ", t.shape());
    return t;
  }
  if (ext == ".png") {
    const io::ImageInfo info = io::image_info(path);
    if (info.bit_depth != 16)
      fail(op, path, ": expected a 16-bit PNG (KITTI disparity × 256), got ", info.bit_depth, " bits");
    if (info.channels != 1) fail(op, path, ": expected one channel, got ", info.channels);
    Tensor<float> t = io::load_image<float>(path);
    float* p = t.data();
    for (int64_t i = 0; i < t.numel(); ++i) p[i] = float(double(p[i]) / 256.0);
    return t;
  }
  fail(op, path, ": unknown disparity file type (expected .pfm or a 16-bit KITTI .png)");
}

// Whether `path` looks like plain stereo data: a .txt list file, or a folder with left/ and right/.
inline bool is_plain_stereo(const std::string& path) {
  if (io::file_exists(path)) return detail::lower_extension(path) == ".txt";
  return detail::plain_is_dir(path + "/left") && detail::plain_is_dir(path + "/right");
}

// The frames of a list file (any regular file is read as one) or of a folder with left/ and right/.
inline std::vector<PlainStereoEntry> list_plain_stereo(const std::string& path) {
  const char* op = "list_plain_stereo";
  if (io::file_exists(path)) return detail::read_plain_stereo_list(path);
  if (!detail::plain_is_dir(path)) fail(op, path, ": no such list file or folder");
  if (!detail::plain_is_dir(path + "/left"))
    fail(op, path, ": neither a list file nor a folder with left/ and right/ (no ", path, "/left)");
  return detail::read_plain_stereo_folder(path);
}

// One frame as a Sample: ids = {id}, image_left / image_right (3×H×W in [0, 1]), disparity_left (1×H×W px, 0 where
// invalid) and disparity_valid (1 where finite and > 0, else 0); the last two only when the entry has a disparity.
inline Sample<float> read_plain_stereo(const PlainStereoEntry& e) {
  const char* op = "read_plain_stereo";
  // A reader's error (a truncated or corrupt file) gets the frame in front of it; the reader's message names the file.
  auto load = [&](auto&& f, const std::string& path) {
    try {
      return f(path);
    } catch (const Error& err) {
      fail(op, "frame '", e.id, "': ", err.what());
    }
  };
  check(!e.left.empty(), op, "frame '", e.id, "' has no left image");
  Sample<float> s;
  s.ids = {e.id};
  s.image_left = load(detail::load_plain_rgb, e.left);
  const int64_t h = s.image_left.size(1), w = s.image_left.size(2);
  if (!e.right.empty()) {
    s.image_right = load(detail::load_plain_rgb, e.right);
    if (s.image_right.size(1) != h || s.image_right.size(2) != w)
      fail(op, "frame '", e.id, "': the right image ", e.right, " is ", s.image_right.shape(), " but the left image ",
           e.left, " is ", s.image_left.shape(), " (H×W must match)");
  }
  if (!e.disparity.empty()) {
    Tensor<float> d = load(load_disparity, e.disparity);
    if (d.size(1) != h || d.size(2) != w)
      fail(op, "frame '", e.id, "': the disparity ", e.disparity, " is ", d.shape(), " but the left image ", e.left,
           " is ", s.image_left.shape(), " (H×W must match)");
    Tensor<float> valid = Tensor<float>::empty(d.shape());
    float* p = d.data();
    float* v = valid.data();
    for (int64_t i = 0; i < d.numel(); ++i) {
      const bool ok = std::isfinite(p[i]) && p[i] > 0;
      v[i] = ok ? 1.f : 0.f;
      if (!ok) p[i] = 0.f;
    }
    s.disparity_left = d;
    s.disparity_valid = valid;
  }
  return s;
}

// The frames of a list file or folder (list_plain_stereo), read by read_plain_stereo.
template <class T = float>
class PlainStereoDataset : public Dataset<T> {
 public:
  explicit PlainStereoDataset(const std::string& path) : entries_(list_plain_stereo(path)) {}
  int64_t size() const override { return int64_t(entries_.size()); }
  const std::vector<PlainStereoEntry>& entries() const { return entries_; }

 protected:
  Sample<T> read(int64_t i) const override { return sample_cast<T>(read_plain_stereo(entries_[size_t(i)])); }

 private:
  std::vector<PlainStereoEntry> entries_;
};

}  // namespace gatedrccb::data
