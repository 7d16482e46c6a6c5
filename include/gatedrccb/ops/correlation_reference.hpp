#pragma once
// Composed references for the fused CREStereo kernels, written only with the engine's own differentiable ops
// (grid_sample, pad, *, mean, reshape, narrow, stack, permute, softmax, unfold): the test oracle of
// group_correlation and convex_upsample, and the baseline the benchmark measures their speed-up against. They
// follow docs/CRESTEREO.md ("Adaptive group correlation", "Convex upsampling") step by step, the way the PyTorch port composes them:
//   Sample:        per candidate k, grid_sample(right, p + flow + shift_k + offset_k; align_corners = true, zeros),
//                  times left, mean over each group's channels; stack over k.
//   WarpThenShift: warp right by the flow once, pad the warped map by edge replication, crop the K shifted windows.
// Pixel coordinates are normalised for grid_sample as 2·q/(size - 1) - 1, so the reference needs H_r, W_r >= 2
// (the fused op has no such limit).
#include <vector>

#include "arithmetic.hpp"
#include "correlation.hpp"
#include "grid_sample.hpp"
#include "pad.hpp"
#include "reduce.hpp"
#include "shape_ops.hpp"
#include "softmax.hpp"
#include "unfold.hpp"

namespace gatedrccb {

namespace detail {
// N×2×H×W pixel grid: channel 0 = x (column), channel 1 = y (row).
template <class T>
Tensor<T> pixel_grid(int64_t N, int64_t H, int64_t W) {
  Tensor<T> g = Tensor<T>::empty({N, 2, H, W});
  T* d = g.data();
  for (int64_t n = 0; n < N; ++n)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) {
        d[((n * 2 + 0) * H + y) * W + x] = T(x);
        d[((n * 2 + 1) * H + y) * W + x] = T(y);
      }
  return g;
}

// Pixel coordinates q (N×2×H×W) -> grid_sample's N×H×W×2 normalised grid for an Hs×Ws image, align_corners = true.
template <class T>
Tensor<T> normalised_grid(const Tensor<T>& q, int64_t Hs, int64_t Ws) {
  const Tensor<T> scale = Tensor<T>::from_vector({1, 2, 1, 1}, {T(2) / T(Ws - 1), T(2) / T(Hs - 1)});
  return permute(q * scale - T(1), {0, 2, 3, 1});
}
}  // namespace detail

template <class T>
Tensor<T> group_correlation_reference(const Tensor<T>& left, const Tensor<T>& right, const Tensor<T>& flow,
                                      const Tensor<T>& offsets, CorrelationWindow window, int64_t groups,
                                      CorrelationMode mode) {
  const Shape os = offsets.defined() ? offsets.shape() : Shape{};
  detail::corr_validate(left.shape(), right.shape(), flow.shape(), offsets.defined() ? &os : nullptr, window, groups,
                        mode);
  const int64_t N = left.size(0), C = left.size(1), H = left.size(2), W = left.size(3);
  const int64_t Hr = right.size(2), Wr = right.size(3), K = window.rows * window.cols, Cg = C / groups;
  const int64_t d = window.dilation, ry = window.rows / 2, rx = window.cols / 2;
  check(Hr >= 2 && Wr >= 2, "group_correlation_reference", "needs right of at least 2×2 pixels, got ",
        right.shape());
  const Tensor<T> base = detail::pixel_grid<T>(N, H, W);
  // Mean over each group's channels of left · s (s N×C×H×W) -> N×G×H×W.
  auto group_mean = [&](const Tensor<T>& s) { return mean(reshape(left * s, {N, groups, Cg, H, W}), 2); };
  std::vector<Tensor<T>> per_k;
  if (mode == CorrelationMode::Sample) {
    const Tensor<T> at = base + flow;
    for (int64_t k = 0; k < K; ++k) {
      const T dx = T((k % window.cols - rx) * d), dy = T((k / window.cols - ry) * d);
      Tensor<T> q = at + Tensor<T>::from_vector({1, 2, 1, 1}, {dx, dy});
      if (offsets.defined()) q = q + narrow(offsets, 1, 2 * k, 2);
      per_k.push_back(group_mean(
          grid_sample(right, detail::normalised_grid(q, Hr, Wr), SampleMode::Bilinear, PaddingMode::Zeros, true)));
    }
  } else {
    check(H >= 2 && W >= 2, "group_correlation_reference", "needs left of at least 2×2 pixels, got ", left.shape());
    const Tensor<T> warped = grid_sample(right, detail::normalised_grid(base + flow, H, W), SampleMode::Bilinear,
                                         PaddingMode::Zeros, true);
    const Tensor<T> padded = pad(warped, {rx * d, rx * d, ry * d, ry * d}, PadMode::Replicate);
    for (int64_t k = 0; k < K; ++k) {
      const int64_t oy = (k / window.cols) * d, ox = (k % window.cols) * d;  // shift + half-width, in the pad
      per_k.push_back(group_mean(narrow(narrow(padded, 2, oy, H), 3, ox, W)));
    }
  }
  return reshape(stack(per_k, 2), {N, groups * K, H, W});  // N×G×K×H×W -> channel g·K + k
}

// RAFT's composition: softmax over the 9 neighbours, unfold(f·flow, 3×3, padding 1), weighted sum, pixel shuffle.
template <class T>
Tensor<T> convex_upsample_reference(const Tensor<T>& flow, const Tensor<T>& mask, int64_t factor) {
  const int64_t N = flow.size(0), C = flow.size(1), H = flow.size(2), W = flow.size(3), f = factor;
  const Tensor<T> m = softmax(reshape(mask, {N, 1, 9, f, f, H, W}), 2);
  const Tensor<T> up = reshape(unfold(flow * T(f), 3, 1, 1), {N, C, 9, 1, 1, H, W});
  const Tensor<T> s = sum(m * up, 2);  // N×C×f×f×H×W
  return reshape(permute(s, {0, 1, 4, 2, 5, 3}), {N, C, f * H, f * W});
}

}  // namespace gatedrccb
