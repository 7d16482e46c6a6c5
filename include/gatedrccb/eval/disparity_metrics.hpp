#pragma once
// Disparity metrics of the stereo benchmarks (docs/EVAL.md, "Plain stereo data and disparity metrics"). For a
// predicted disparity p and a ground truth g [px] over the pixels that count (valid > 0 and g finite), with
// e = |p − g|:
//   EPE    = mean(e) [px]                                    (end-point error; Scene Flow, Middlebury "avgerr")
//   bad-N  = 100 · mean(e > N) [%], N = 1, 2, 3              (Middlebury's bad-N: error above N pixels, strict)
//   D1-all = 100 · mean(e > 3 and e > 0.05 · |g|) [%]        (KITTI 2015: an outlier errs by more than 3 px AND
//                                                             more than 5 % of the true disparity; "all" pixels
//                                                             of the ground truth, not only non-occluded ones)
// Sums are in double, in row-major order (deterministic). A frame without a pixel that counts gives pixels = 0,
// frames = 0 and NaN metrics (not an error: a test frame may have no ground truth; a NaN cannot be mistaken for a
// score), and DisparityMetricsMean skips it. A non-finite prediction at a pixel that counts is an error naming how
// many there are and the first one (a network that produced NaN must not be scored); outside those pixels any
// prediction value is ignored (a prediction file may mark "no prediction" with inf, as Middlebury's files do).
// The mean over frames averages the per-frame metrics (as eval's depth metrics do), it does not pool pixels.
#include <cmath>
#include <cstdint>
#include <limits>

#include "../core/tensor.hpp"

namespace gatedrccb::eval {

struct DisparityMetrics {
  double epe = std::numeric_limits<double>::quiet_NaN();     // [px]
  double bad1 = std::numeric_limits<double>::quiet_NaN();    // [%]
  double bad2 = std::numeric_limits<double>::quiet_NaN();    // [%]
  double bad3 = std::numeric_limits<double>::quiet_NaN();    // [%]
  double d1_all = std::numeric_limits<double>::quiet_NaN();  // [%]
  int64_t pixels = 0;  // counted pixels (summed over frames for a mean)
  int64_t frames = 0;  // frames that contributed (1 for a frame with pixels, 0 without)
  bool valid() const { return frames > 0; }
};

namespace detail {
// H and W of a 1×H×W or H×W map; false for any other shape.
inline bool disparity_hw(const Shape& s, int64_t& h, int64_t& w) {
  if (s.size() == 2) {
    h = s[0], w = s[1];
    return true;
  }
  if (s.size() == 3 && s[0] == 1) {
    h = s[1], w = s[2];
    return true;
  }
  return false;
}
}  // namespace detail

// The metrics of one frame. pred, gt and valid are 1×H×W or H×W (each either form) with one H and W; a pixel
// counts where valid > 0 and gt is finite.
inline DisparityMetrics disparity_metrics(const Tensor<float>& pred, const Tensor<float>& gt,
                                          const Tensor<float>& valid) {
  const char* op = "disparity_metrics";
  check(pred.defined() && gt.defined() && valid.defined(), op,
        "prediction, ground truth and valid mask must all be defined");
  int64_t hp = 0, wp = 0, hg = 0, wg = 0, hv = 0, wv = 0;
  const bool shapes_ok = detail::disparity_hw(pred.shape(), hp, wp) && detail::disparity_hw(gt.shape(), hg, wg) &&
                         detail::disparity_hw(valid.shape(), hv, wv);
  if (!shapes_ok || hp != hg || wp != wg || hv != hg || wv != wg)
    fail(op, "prediction ", pred.shape(), ", ground truth ", gt.shape(), " and valid mask ", valid.shape(),
         " must be 1×H×W or H×W of one H and W");
  const Tensor<float> pc = pred.detached_contiguous(), gc = gt.detached_contiguous(), vc = valid.detached_contiguous();
  const float* p = pc.data();
  const float* g = gc.data();
  const float* v = vc.data();
  const int64_t n = hg * wg;
  double sum = 0;
  int64_t count = 0, b1 = 0, b2 = 0, b3 = 0, d1 = 0, bad_pred = 0, first_bad = -1;
  for (int64_t i = 0; i < n; ++i) {
    if (!(v[i] > 0) || !std::isfinite(g[i])) continue;
    if (!std::isfinite(p[i])) {
      if (first_bad < 0) first_bad = i;
      ++bad_pred;
      continue;
    }
    const double e = std::abs(double(p[i]) - double(g[i]));
    sum += e;
    b1 += e > 1.0;
    b2 += e > 2.0;
    b3 += e > 3.0;
    d1 += e > 3.0 && e > 0.05 * std::abs(double(g[i]));
    ++count;
  }
  if (bad_pred > 0)
    fail(op, bad_pred, " non-finite predicted disparities at pixels with ground truth (the first at y=",
         first_bad / wg, ", x=", first_bad % wg, ": ", p[first_bad], ")");
  DisparityMetrics m;
  if (count == 0) return m;
  const double c = double(count);
  m.epe = sum / c;
  m.bad1 = 100.0 * double(b1) / c;
  m.bad2 = 100.0 * double(b2) / c;
  m.bad3 = 100.0 * double(b3) / c;
  m.d1_all = 100.0 * double(d1) / c;
  m.pixels = count;
  m.frames = 1;
  return m;
}

// Mean over frames of per-frame metrics; frames without counted pixels are skipped (and counted in skipped()).
class DisparityMetricsMean {
 public:
  void add(const DisparityMetrics& m) {
    if (!m.valid()) {
      ++skipped_;
      return;
    }
    epe_ += m.epe;
    b1_ += m.bad1;
    b2_ += m.bad2;
    b3_ += m.bad3;
    d1_ += m.d1_all;
    pixels_ += m.pixels;
    frames_ += m.frames;
  }
  // NaN metrics (and frames = 0) until a frame with pixels was added.
  DisparityMetrics mean() const {
    DisparityMetrics m;
    m.pixels = pixels_;
    m.frames = frames_;
    if (frames_ == 0) return m;
    const double f = double(frames_);
    m.epe = epe_ / f;
    m.bad1 = b1_ / f;
    m.bad2 = b2_ / f;
    m.bad3 = b3_ / f;
    m.d1_all = d1_ / f;
    return m;
  }
  int64_t skipped() const { return skipped_; }

 private:
  double epe_ = 0, b1_ = 0, b2_ = 0, b3_ = 0, d1_ = 0;
  int64_t pixels_ = 0, frames_ = 0, skipped_ = 0;
};

}  // namespace gatedrccb::eval
