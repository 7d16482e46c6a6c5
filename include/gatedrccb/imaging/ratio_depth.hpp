#pragma once
// A simple, learning-free baseline: depth from the gated slices' intensity ratios (the classic range-gated idea;
// the demo's reference numbers). Per pixel: remove the dark level D_k and the ambient Λ (estimated from the long
// passive capture: Λ ≈ (P − D_p)·ambient_us / t_long, the same ambient both see), then the albedo cancels in
// r_k = s_k / Σ s_j (where the long capture saturates, the short one estimates Λ), and z is the range whose normalised profile C_k(z)/Σ_j C_j(z) is closest to r (a table over
// [z_min, z_max]). Pixels whose gated signal Σ s_k is below `min_signal` (normalised units) get no estimate
// (0), or with `fill` the median of the other estimates (measured on the demo frames: better than filling with
// z_max, because most low-signal pixels are dark road at grazing angles, not sky).
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "../core/parallel.hpp"
#include "../core/tensor.hpp"
#include "gating.hpp"
#include "sensors.hpp"

namespace gatedrccb::imaging {

struct RatioDepthOptions {
  double z_min = 3.0, z_max = 160.0, step = 0.1;
  double min_signal = 0.03;  // Σ_k s_k below this: no estimate
  bool fill = true;
};

// slices: 3×H×W in DN; passive: 2×H×W in DN (short, long exposure, as the simulator writes them) captured with
// exposures_us; a 1×H×W passive is taken as the long capture alone. Returns 1×H×W depth [m].
inline Tensor<float> ratio_depth(const Tensor<float>& slices, const Tensor<float>& passive,
                                 std::array<double, 2> exposures_us, const GatedSensorConfig& sensor = {},
                                 const RatioDepthOptions& opt = {}) {
  check(slices.defined() && slices.dim() == 3 && slices.size(0) == 3, "ratio_depth", "slices must be 3×H×W, got ",
        slices.defined() ? slices.shape() : Shape{});
  const int64_t h = slices.size(1), w = slices.size(2), hw = h * w;
  check(passive.defined() && passive.dim() == 3 && (passive.size(0) == 1 || passive.size(0) == 2) &&
            passive.size(1) == h && passive.size(2) == w,
        "ratio_depth", "passive captures ", passive.defined() ? passive.shape() : Shape{}, " must be [2,", h, ",", w,
        "] or [1,", h, ",", w, "]");
  check(exposures_us[0] > 0 && exposures_us[1] > 0 && opt.z_max > opt.z_min && opt.step > 0, "ratio_depth",
        "bad exposures or range");
  const bool two = passive.size(0) == 2;
  const GatingConfig& g = sensor.gating;
  std::vector<std::array<float, 3>> table;
  std::vector<float> zs;
  for (double z = opt.z_min; z <= opt.z_max; z += opt.step) {
    const double c0 = gating_profile(g, 0, z), c1 = gating_profile(g, 1, z), c2 = gating_profile(g, 2, z);
    const double s = c0 + c1 + c2;
    if (!(s > 0)) continue;
    table.push_back({float(c0 / s), float(c1 / s), float(c2 / s)});
    zs.push_back(float(z));
  }
  const Tensor<float> sc = slices.detached_contiguous(), pc = passive.detached_contiguous();
  Tensor<float> out = Tensor<float>::empty({1, h, w});
  const float *sp = sc.data(), *pp = pc.data();
  float* o = out.data();
  parallel_for(0, hw, 256, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const double plong = pp[(two ? hw : 0) + i];
      const bool use_short = two && plong >= 1000.0;
      const double pv = use_short ? pp[i] : plong, ex = use_short ? exposures_us[0] : exposures_us[1];
      const double lam = std::max(0.0, pv / 1023.0 - sensor.passive_dark) * sensor.ambient_us / ex;
      double s[3], tot = 0;
      for (int k = 0; k < 3; ++k) {
        s[k] = std::max(0.0, sp[k * hw + i] / 1023.0 - g.dark[size_t(k)] - lam);
        tot += s[k];
      }
      if (tot < opt.min_signal) {
        o[i] = 0;
        continue;
      }
      const float r0 = float(s[0] / tot), r1 = float(s[1] / tot), r2 = float(s[2] / tot);
      float best = 1e30f;
      size_t bi = 0;
      for (size_t j = 0; j < table.size(); ++j) {
        const float d0 = r0 - table[j][0], d1 = r1 - table[j][1], d2 = r2 - table[j][2];
        const float d = d0 * d0 + d1 * d1 + d2 * d2;
        if (d < best) best = d, bi = j;
      }
      o[i] = zs[bi];
    }
  });
  if (opt.fill) {
    std::vector<float> valid;
    for (int64_t i = 0; i < hw; ++i)
      if (o[i] > 0) valid.push_back(o[i]);
    float med = float(0.5 * (opt.z_min + opt.z_max));
    if (!valid.empty()) {
      std::nth_element(valid.begin(), valid.begin() + long(valid.size() / 2), valid.end());
      med = valid[valid.size() / 2];
    }
    for (int64_t i = 0; i < hw; ++i)
      if (!(o[i] > 0)) o[i] = med;
  }
  return out;
}

}  // namespace gatedrccb::imaging
