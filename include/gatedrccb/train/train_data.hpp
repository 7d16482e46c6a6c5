#pragma once
// The trainer's data pipeline (docs/TRAINING.md, "Data"): the frames of a split of this project's layout, the order
// they are drawn in, and the random crop, padding and photometric jitter of one batch.
//
//   resolve_split(root, name) -> ids: splits/<name>.txt, or <name>_day.txt + <name>_night.txt (the simulator writes
//     train_day/train_night, ...); a name with neither is an empty split (validation is then skipped).
//   TrainFrames(root, name): the frames of a split with the dataset's calibration and gating configuration
//     (calib.json "extra.gating", data/gating_json.hpp; the defaults when there is none); or of plain stereo data
//     (plain_stereo_split below), for model crestereo.
//   sample_index(frames, seed, position): the frame of the position-th sample drawn: epoch e = position / n walks a
//     permutation of the n frames (Fisher–Yates from Generator(seed, kOrderStream).split(e)), so the order depends
//     only on the seed and the position and a resumed run needs nothing but the position to continue it.
//   make_train_batch(frames, cfg, position, count): `count` samples from `position` on, each cropped per crop_plan
//     (run_config.hpp) at a random offset, padded, jittered, collated -> TrainBatch. Each sample's randomness comes
//     from Generator(seed, kAugmentStream).split(its position): deterministic for any thread count and on resume.
//
// The crop keeps the calibration consistent: it is cut at (y0, x0) in gated pixels (image pixels for crestereo) and
// the principal points move with it (c_x − x0, c_y − y0); the RCCB images are cut over the same field of view at
// resolution_ratio× (r·y0, r·x0, r·crop), their principal points moved by r·x0, r·y0; the poses do not change.
// A frame smaller than the crop clamps the crop; the cut is padded at the bottom and right to input_h × input_w
// (images by edge replication, ground truth with 0 = no value) and TrainBatch::valid is 0 on the padded pixels.
// (crestereo, which reads the gated or image pair only, gets no RCCB images: they are dropped, not cropped.)
// Photometric jitter (augment.photometric) changes TrainBatch::input only; TrainBatch::clean keeps the measured
// images that the losses compare: the gated images (slices and passive, both views) get one common gain in
// [0.8, 1.2] (their intensity ratios carry depth), the RCCB pair one gamma, contrast and brightness each in
// [0.8, 1.2], clipped to [0, 1]. Model crestereo's supervised augmentations (augment.hpp, docs/TRAINING.md
// "Augmentation"), in CREStereo's order: flip (mirror-swap of the pair where right-view ground truth exists; the
// left-only fields are dropped from every sample when it is on, so the batch collates), scale (a random rescale
// by U(lo', 1) with lo' = max(0.6, crop / frame), so the rescaled frame still holds the crop), then the crop, the
// photometric jitter, right_shift (the right input image rotated by U(−0.1°, 0.1°) and shifted by U(−2, 2) rows,
// edge-padded so no black rows enter the crop, p = 0.5) and occlusion (a rectangle of the right input image filled
// with its mean colour, half-sizes scaled to the crop, p = 0.5); the last two change TrainBatch::input only. The
// Gated-RCCB model refuses them (RunConfig::validate).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/generator.hpp"
#include "../core/tensor.hpp"
#include "../data/collate.hpp"
#include "../data/gating_json.hpp"
#include "../data/own_layout.hpp"
#include "../data/plain_stereo.hpp"
#include "../data/sample.hpp"
#include "../imaging/gating.hpp"
#include "../io/atomic_file.hpp"
#include "augment.hpp"
#include "run_config.hpp"

namespace gatedrccb::train {

inline constexpr uint64_t kOrderStream = 0x6f72646572ull;    // "order"
inline constexpr uint64_t kAugmentStream = 0x6175676dull;    // "augm"

inline std::vector<std::string> resolve_split(const std::string& root, const std::string& name) {
  std::vector<std::string> ids;
  auto add = [&](const std::string& n) {
    for (const auto& e : data::read_split(root, n)) ids.push_back(e.id);
  };
  if (io::file_exists(root + "/splits/" + name + ".txt")) {
    add(name);
  } else {
    for (const char* part : {"_day", "_night"})
      if (io::file_exists(root + "/splits/" + name + part + ".txt")) add(name + part);
  }
  return ids;
}

// Plain stereo data (data/plain_stereo.hpp: a list file, or a folder with left/ right/ [disp/]) for model
// crestereo: split `name` is the list file <folder>/<name>.txt when it exists (the folder of a list-file dataset),
// else the whole dataset for "train" and "all", else empty (so validation is skipped unless a <val_split>.txt is
// there).
inline std::vector<data::PlainStereoEntry> plain_stereo_split(const std::string& root, const std::string& name) {
  const bool list = io::file_exists(root);
  const std::string dir = list ? std::filesystem::path(root).parent_path().string() : root;
  const std::string file = (dir.empty() ? std::string(".") : dir) + "/" + name + ".txt";
  if (io::file_exists(file) && std::filesystem::path(file) != std::filesystem::path(root))
    return data::list_plain_stereo(file);
  if (name == "train" || name == "all") return data::list_plain_stereo(root);
  return {};
}

class TrainFrames {
 public:
  TrainFrames(std::string root, const std::string& split) : root_(std::move(root)), split_(split) {
    if (data::is_plain_stereo(root_)) {
      plain_ = true;
      entries_ = plain_stereo_split(root_, split);
      for (const auto& e : entries_) ids_.push_back(e.id);
      return;
    }
    check(io::file_exists(root_ + "/splits/all.txt") || io::file_exists(root_ + "/splits/" + split + ".txt") ||
              io::file_exists(root_ + "/splits/" + split + "_day.txt"),
          "train", root_, ": not a dataset in this project's layout (no splits/all.txt; `gatedrccb simulate` writes ",
          "one) nor plain stereo data (a list file, or a folder with left/ and right/)");
    ids_ = resolve_split(root_, split);
    const std::string cp = data::calibration_path(root_);
    if (io::file_exists(cp)) {
      calib_ = io::load_calibration(cp);
      has_calib_ = true;
      if (calib_.extra.contains("gating")) gating_ = data::gating_from_json(calib_.extra["gating"], cp);
    }
  }
  int64_t size() const { return int64_t(ids_.size()); }
  const std::vector<std::string>& ids() const { return ids_; }
  const std::string& root() const { return root_; }
  const std::string& split() const { return split_; }
  bool has_calibration() const { return has_calib_; }
  bool plain_stereo() const { return plain_; }
  const imaging::GatingConfig& gating() const { return gating_; }
  data::Sample<float> get(int64_t i) const {
    check(i >= 0 && i < size(), "TrainFrames::get", "index ", i, " out of range for ", size(), " frames");
    if (plain_) return data::read_plain_stereo(entries_[size_t(i)]);
    return data::read_frame(root_, ids_[size_t(i)], has_calib_ ? &calib_ : nullptr);
  }

 private:
  std::string root_, split_;
  std::vector<std::string> ids_;
  std::vector<data::PlainStereoEntry> entries_;  // plain stereo data
  bool plain_ = false;
  io::Calibration calib_;
  bool has_calib_ = false;
  imaging::GatingConfig gating_ = imaging::GatingConfig::defaults();
};

// The frame index of sample `position` of a run with `n` frames (see the file comment).
inline int64_t sample_index(int64_t n, uint64_t seed, int64_t position) {
  check(n >= 1 && position >= 0, "sample_index", "needs n >= 1 and position >= 0, got ", n, " and ", position);
  const int64_t epoch = position / n, k = position % n;
  Generator g = Generator(seed, kOrderStream).split(uint64_t(epoch));
  std::vector<int64_t> perm(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) perm[size_t(i)] = i;
  for (int64_t i = n - 1; i > 0; --i) std::swap(perm[size_t(i)], perm[size_t(g.randint(uint64_t(i + 1)))]);
  return perm[size_t(k)];
}

struct TrainBatch {
  data::Sample<float> clean;  // cropped, padded, collated: what the losses compare
  data::Sample<float> input;  // the same with the photometric jitter on the images: what the network reads
  Tensor<float> valid;        // N×1×input_h×input_w on the gated (crestereo: image) grid, 0 on padded pixels
  CropPlan plan;
  std::vector<int64_t> frames;  // the frame index of each sample
};

namespace detail {

// x C×H×W: the block [y0, y0 + h) × [x0, x0 + w), padded to oh × ow (edge replication, or zeros).
inline Tensor<float> crop_pad(const Tensor<float>& x, int64_t y0, int64_t x0, int64_t h, int64_t w, int64_t oh,
                              int64_t ow, bool replicate) {
  const Tensor<float> c = x.contiguous();
  check(c.dim() == 3 && y0 >= 0 && x0 >= 0 && y0 + h <= c.size(1) && x0 + w <= c.size(2), "make_train_batch",
        "crop ", h, "x", w, " at (", y0, ", ", x0, ") does not fit ", c.shape());
  const int64_t C = c.size(0), H = c.size(1), W = c.size(2);
  Tensor<float> out = Tensor<float>::empty({C, oh, ow});
  const float* s = c.data();
  float* d = out.data();
  for (int64_t ch = 0; ch < C; ++ch)
    for (int64_t y = 0; y < oh; ++y)
      for (int64_t xx = 0; xx < ow; ++xx) {
        const bool in = y < h && xx < w;
        const int64_t sy = y0 + std::min(y, h - 1), sx = x0 + std::min(xx, w - 1);
        d[(ch * oh + y) * ow + xx] = in || replicate ? s[(ch * H + sy) * W + sx] : 0.f;
      }
  return out;
}

inline Tensor<float> shift_principal_point(const Tensor<float>& K, double dx, double dy) {
  if (!K.defined()) return K;
  Tensor<float> k = K.contiguous().clone().detach();
  k.data()[2] = float(double(k.data()[2]) - dx);
  k.data()[5] = float(double(k.data()[5]) - dy);
  return k;
}

inline Tensor<float> map_values(const Tensor<float>& x, double gamma, double contrast, double gain) {
  if (!x.defined()) return x;
  std::vector<float> v = x.contiguous().to_vector();
  for (float& e : v) {
    double y = std::pow(std::max(0.0, double(e)), gamma);
    y = ((y - 0.5) * contrast + 0.5) * gain;
    e = float(std::min(1.0, std::max(0.0, y)));
  }
  return Tensor<float>::from_vector(x.shape(), v);
}

}  // namespace detail

// One sample cropped and padded per the plan at a random offset drawn from `gen`; `ratio` is the RCCB images'
// resolution over the gated one (1 for crestereo, which reads only gated or image fields).
inline data::Sample<float> crop_sample(const data::Sample<float>& s, const RunConfig& cfg, int64_t ratio,
                                       Generator& gen, CropPlan* plan_out, Tensor<float>* valid_out) {
  const char* op = "make_train_batch";
  const bool gated = cfg.model.name == ModelKind::GatedRCCB;
  const Tensor<float>& ref = gated || !s.image_left.defined() ? s.gated_left : s.image_left;
  check(ref.defined() && ref.dim() == 3, op, "sample ", s.ids.empty() ? std::string("?") : s.ids[0],
        " has no gated_left (or image_left) image to crop");
  const int64_t H = ref.size(1), W = ref.size(2);
  const CropPlan p = crop_plan(cfg, H, W);
  const int64_t y0 = int64_t(gen.randint(uint64_t(H - p.crop_h + 1)));
  const int64_t x0 = int64_t(gen.randint(uint64_t(W - p.crop_w + 1)));
  data::Sample<float> o = s;
  auto base = [&](Tensor<float> data::Sample<float>::*m, bool image) {
    const Tensor<float>& t = s.*m;
    if (!t.defined()) return;
    check(t.dim() == 3 && t.size(1) == H && t.size(2) == W, op, "a field of ", t.shape(), " is not on the ", H, "x", W,
          " grid of the frame");
    o.*m = detail::crop_pad(t, y0, x0, p.crop_h, p.crop_w, p.input_h, p.input_w, image);
  };
  using S = data::Sample<float>;
  for (auto m : {&S::gated_left, &S::gated_right, &S::passive_left, &S::passive_right, &S::ambient_left,
                 &S::ambient_right, &S::image_left, &S::image_right})
    base(m, true);
  for (auto m : {&S::depth_left, &S::depth_right, &S::lidar_sparse, &S::lidar_dense, &S::lidar_sparse_valid,
                 &S::lidar_dense_valid, &S::semantic, &S::disparity_left, &S::disparity_right, &S::disparity_valid})
    base(m, false);
  for (auto m : {&S::rccb_left, &S::rccb_right}) {
    const Tensor<float>& t = s.*m;
    if (!gated) o.*m = Tensor<float>();  // crestereo reads the gated or image pair only
    if (!t.defined() || !gated) continue;
    check(t.dim() == 3 && t.size(1) == ratio * H && t.size(2) == ratio * W, op, "RCCB image ", t.shape(),
          " is not resolution_ratio = ", ratio, " times the gated frame ", H, "x", W,
          " (model.gated_rccb.resolution_ratio must be the dataset's)");
    o.*m = detail::crop_pad(t, ratio * y0, ratio * x0, ratio * p.crop_h, ratio * p.crop_w, ratio * p.input_h,
                            ratio * p.input_w, true);
  }
  o.K_gated_left = detail::shift_principal_point(s.K_gated_left, double(x0), double(y0));
  o.K_gated_right = detail::shift_principal_point(s.K_gated_right, double(x0), double(y0));
  o.K_rccb_left = detail::shift_principal_point(s.K_rccb_left, double(ratio * x0), double(ratio * y0));
  o.K_rccb_right = detail::shift_principal_point(s.K_rccb_right, double(ratio * x0), double(ratio * y0));
  Tensor<float> valid = Tensor<float>::zeros({1, p.input_h, p.input_w});
  for (int64_t y = 0; y < p.crop_h; ++y)
    for (int64_t x = 0; x < p.crop_w; ++x) valid.data()[y * p.input_w + x] = 1.f;
  if (plan_out) *plan_out = p;
  if (valid_out) *valid_out = valid;
  return o;
}

// The network's view of a cropped sample: the photometric jitter of the file comment, drawn from `gen`.
inline data::Sample<float> jitter_sample(const data::Sample<float>& s, Generator& gen) {
  data::Sample<float> o = s;
  auto u = [&]() { return 0.8 + 0.4 * gen.uniform(); };
  const double g = u();
  for (auto m : {&data::Sample<float>::gated_left, &data::Sample<float>::gated_right,
                 &data::Sample<float>::passive_left, &data::Sample<float>::passive_right})
    o.*m = detail::map_values(s.*m, 1.0, 1.0, g);
  const double gamma = u(), contrast = u(), gain = u();
  for (auto m : {&data::Sample<float>::rccb_left, &data::Sample<float>::rccb_right, &data::Sample<float>::image_left,
                 &data::Sample<float>::image_right})
    o.*m = detail::map_values(s.*m, gamma, contrast, gain);
  return o;
}

inline TrainBatch make_train_batch(const TrainFrames& frames, const RunConfig& cfg, int64_t position, int64_t count) {
  check(frames.size() >= cfg.data.batch, "train", "split '", frames.split(), "' of ", frames.root(), " has ",
        frames.size(), " frames, fewer than one batch of data.batch = ", cfg.data.batch);
  const int64_t ratio = cfg.model.name == ModelKind::GatedRCCB ? cfg.model.gated_rccb.resolution_ratio : 1;
  std::vector<data::Sample<float>> clean, input;
  std::vector<Tensor<float>> valids;
  TrainBatch b;
  for (int64_t k = 0; k < count; ++k) {
    const int64_t pos = position + k;
    const int64_t idx = sample_index(frames.size(), cfg.seed, pos);
    Generator gen = Generator(cfg.seed, kAugmentStream).split(uint64_t(pos));
    Tensor<float> valid;
    const AugmentConfig& aug = cfg.data.augment;
    const bool cre = cfg.model.name == ModelKind::CREStereo;
    data::Sample<float> f = frames.get(idx);
    if (cre && aug.flip) {
      drop_left_only_fields(f);
      flip_swap(f, gen);
    }
    if (cre && aug.scale) {
      const Tensor<float>& ref = f.image_left.defined() ? f.image_left : f.gated_left;
      check(ref.defined() && ref.dim() == 3, "make_train_batch", "augment.scale: the sample has no image to scale");
      const double lo = std::max({0.6, double(cfg.data.crop[0]) / double(ref.size(1)),
                                  double(cfg.data.crop[1]) / double(ref.size(2))});
      if (lo < 1.0) random_rescale(f, gen, lo, 1.0);
    }
    data::Sample<float> c = crop_sample(f, cfg, ratio, gen, &b.plan, &valid);
    data::Sample<float> in = aug.photometric ? jitter_sample(c, gen) : c;
    if (cre && aug.right_shift)
      right_rectification_jitter(crestereo_right_image(in), gen, 0.5, 0.1, 2.0, PaddingMode::Border);
    if (cre && aug.occlusion) {
      const HalfSizeRange r = occlusion_half_range(b.plan.input_h, b.plan.input_w);
      occlude_right(crestereo_right_image(in), gen, 0.5, r.lo, r.hi);
    }
    input.push_back(std::move(in));
    clean.push_back(std::move(c));
    valids.push_back(valid);
    b.frames.push_back(idx);
  }
  b.clean = data::collate(clean);
  b.input = data::collate(input);
  const Shape vs = valids[0].shape();
  b.valid = Tensor<float>::empty({count, vs[0], vs[1], vs[2]});
  const int64_t per = valids[0].numel();
  for (int64_t k = 0; k < count; ++k) {
    check(valids[size_t(k)].shape() == vs, "make_train_batch", "the frames of one batch have different sizes");
    std::copy(valids[size_t(k)].data(), valids[size_t(k)].data() + per, b.valid.data() + k * per);
  }
  return b;
}

}  // namespace gatedrccb::train
