#pragma once
// Depth metrics of the gated-depth literature, exactly as docs/IMAGING.md ("Evaluation") and docs/GATED.md state
// them. For a prediction p and a ground truth g (metres) over the points that count:
//   RMSE = sqrt(mean((p - g)^2)) [m],  MAE = mean(|p - g|) [m],  ARD = mean(|p - g| / g) (a fraction, not %),
//   δ_i  = 100 · mean(max(p/g, g/p) < 1.25^i) [%], i = 1, 2, 3.
// Two protocols:
//  - the paper's (Protocol::Range): a point counts when g > 0 and lo <= g <= hi (both bounds inclusive; the
//    paper's ranges are 0–160 m on sparse LiDAR, 0–220 m and 100–220 m on accumulated LiDAR); the prediction is
//    clipped to the physical range [0.1, 250] m first; the ground truth is not altered.
//  - Gated2Depth-compatible (Protocol::ClipBoth): every point with g > 0 inside the 980×420 centre crop of a
//    1280×720 frame counts, and both p and g are clipped to [3, 80] m (a g of 1.5 m counts as 3 m, as Gated2Depth's
//    and Gated2Gated's eval scripts do). Frames of another size (simulated with --scale) get the same crop scaled
//    by W/1280 and H/720, rounded to whole pixels.
// A prediction of exactly 0 means "no prediction here" (the convention of the prediction files: e.g. the pixels a
// reprojection into the gated-left view could not cover): such a point is left out of every metric and counted in
// Metrics::uncovered, never scored as 0.1 m. Negative predictions are clipped like any other value.
// Metrics are computed per frame; a frame without a single counted point is skipped; the reported value is the
// mean over frames (never over pooled points). Day and night are aggregated separately by the caller (eval/report).
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "../core/tensor.hpp"

namespace gatedrccb::eval {

enum class Protocol { Range, ClipBoth };

struct EvalRange {
  std::string name;          // e.g. "0-160m"
  double lo = 0, hi = 160;   // metres
  Protocol protocol = Protocol::Range;
  double pred_min = 0.1, pred_max = 250;  // Range: the prediction's clip (the physical range)
  bool g2d_crop = false;                  // ClipBoth: the 980×420 centre crop
};

// The paper's ranges (Table 1 uses the first, Table 2 all three) and the Gated2Depth-compatible protocol.
inline EvalRange range_sparse_0_160() { return {"0-160m", 0, 160, Protocol::Range, 0.1, 250, false}; }
inline EvalRange range_accumulated_0_220() { return {"0-220m", 0, 220, Protocol::Range, 0.1, 250, false}; }
inline EvalRange range_accumulated_100_220() { return {"100-220m", 100, 220, Protocol::Range, 0.1, 250, false}; }
inline EvalRange range_gated2depth() { return {"g2d-3-80m", 3, 80, Protocol::ClipBoth, 3, 80, true}; }

struct Metrics {
  double rmse = std::numeric_limits<double>::quiet_NaN();
  double mae = std::numeric_limits<double>::quiet_NaN();
  double ard = std::numeric_limits<double>::quiet_NaN();
  double delta1 = std::numeric_limits<double>::quiet_NaN();
  double delta2 = std::numeric_limits<double>::quiet_NaN();
  double delta3 = std::numeric_limits<double>::quiet_NaN();
  int64_t points = 0;  // counted points (summed over frames for an aggregate)
  int64_t uncovered = 0;  // points with ground truth but a prediction of 0 ("none"), left out (summed likewise)
  int64_t frames = 0;  // frames that contributed (1 for a frame with points, 0 without)
  bool valid() const { return frames > 0; }
};

// Rows [y0, y1) and columns [x0, x1) of the Gated2Depth crop for an H×W frame: 150 px from every side at 1280×720.
struct Crop {
  int64_t y0 = 0, y1 = 0, x0 = 0, x1 = 0;
};
inline Crop gated2depth_crop(int64_t h, int64_t w) {
  const int64_t cw = int64_t(std::llround(double(w) * 980.0 / 1280.0));
  const int64_t ch = int64_t(std::llround(double(h) * 420.0 / 720.0));
  Crop c;
  c.x0 = (w - cw) / 2;
  c.x1 = c.x0 + cw;
  c.y0 = (h - ch) / 2;
  c.y1 = c.y0 + ch;
  return c;
}

namespace detail {
// The frame's H and W from a 1×H×W or H×W tensor.
inline void frame_hw(const Shape& s, int64_t& h, int64_t& w, const char* what) {
  if (s.size() == 2) {
    h = s[0];
    w = s[1];
  } else if (s.size() == 3 && s[0] == 1) {
    h = s[1];
    w = s[2];
  } else {
    fail("depth_metrics", what, " must be H×W or 1×H×W, got ", s);
  }
}
}  // namespace detail

// Metrics of one frame. pred and gt are H×W or 1×H×W depth maps in metres of the same H and W; gt = 0 (or any
// g <= 0, or a non-finite g) means "no ground truth". A NaN prediction at a counted point throws (readers should
// have caught it); +-inf predictions are clipped like any other value.
template <class T>
Metrics depth_metrics(const Tensor<T>& pred, const Tensor<T>& gt, const EvalRange& r) {
  int64_t hp, wp, hg, wg;
  detail::frame_hw(pred.shape(), hp, wp, "prediction");
  detail::frame_hw(gt.shape(), hg, wg, "ground truth");
  check(hp == hg && wp == wg, "depth_metrics", "prediction ", pred.shape(), " and ground truth ", gt.shape(),
        " differ in size");
  check(r.lo <= r.hi && r.pred_min <= r.pred_max, "depth_metrics", "range '", r.name, "' has lo > hi");
  const Tensor<T> pc = pred.detached_contiguous(), gc = gt.detached_contiguous();
  const T* p = pc.data();
  const T* g = gc.data();
  Crop c{0, hg, 0, wg};
  if (r.g2d_crop) c = gated2depth_crop(hg, wg);
  // Sums in double, in row-major order (deterministic).
  double se = 0, ae = 0, re = 0;
  int64_t n = 0, d1 = 0, d2 = 0, d3 = 0, uncovered = 0;
  const double t1 = 1.25, t2 = 1.25 * 1.25, t3 = 1.25 * 1.25 * 1.25;
  for (int64_t y = c.y0; y < c.y1; ++y)
    for (int64_t x = c.x0; x < c.x1; ++x) {
      double gv = double(g[y * wg + x]);
      if (!(gv > 0) || !std::isfinite(gv)) continue;
      double pv = double(p[y * wg + x]);
      if (r.protocol == Protocol::Range) {
        if (gv < r.lo || gv > r.hi) continue;
      } else {
        gv = std::min(std::max(gv, r.lo), r.hi);
      }
      if (std::isnan(pv)) fail("depth_metrics", "prediction is NaN at pixel (y=", y, ", x=", x, ")");
      if (pv == 0) {
        ++uncovered;
        continue;
      }
      pv = std::min(std::max(pv, r.pred_min), r.pred_max);
      const double e = pv - gv;
      se += e * e;
      ae += std::abs(e);
      re += std::abs(e) / gv;
      const double ratio = std::max(pv / gv, gv / pv);
      d1 += ratio < t1;
      d2 += ratio < t2;
      d3 += ratio < t3;
      ++n;
    }
  Metrics m;
  m.uncovered = uncovered;
  if (n == 0) return m;
  const double dn = double(n);
  m.rmse = std::sqrt(se / dn);
  m.mae = ae / dn;
  m.ard = re / dn;
  m.delta1 = 100.0 * double(d1) / dn;
  m.delta2 = 100.0 * double(d2) / dn;
  m.delta3 = 100.0 * double(d3) / dn;
  m.points = n;
  m.frames = 1;
  return m;
}

// Mean over frames of per-frame metrics (frames without points are skipped).
class MetricsMean {
 public:
  void add(const Metrics& m) {
    uncovered_ += m.uncovered;
    if (!m.valid()) return;
    rmse_ += m.rmse;
    mae_ += m.mae;
    ard_ += m.ard;
    d1_ += m.delta1;
    d2_ += m.delta2;
    d3_ += m.delta3;
    points_ += m.points;
    ++frames_;
  }
  Metrics mean() const {
    Metrics m;
    m.points = points_;
    m.frames = frames_;
    m.uncovered = uncovered_;
    if (frames_ == 0) return m;
    const double f = double(frames_);
    m.rmse = rmse_ / f;
    m.mae = mae_ / f;
    m.ard = ard_ / f;
    m.delta1 = d1_ / f;
    m.delta2 = d2_ / f;
    m.delta3 = d3_ / f;
    return m;
  }

 private:
  double rmse_ = 0, mae_ = 0, ard_ = 0, d1_ = 0, d2_ = 0, d3_ = 0;
  int64_t points_ = 0, frames_ = 0, uncovered_ = 0;
};

}  // namespace gatedrccb::eval
