#pragma once
// grid_sample(input N×C×H×W, grid N×H_out×W_out×2, mode, padding_mode, align_corners) -> N×C×H_out×W_out, exactly
// torch.nn.functional.grid_sample (2-D): grid holds normalised (x, y) in [-1, 1], x first;
//   align_corners = true:  x_pix = (x + 1) / 2 * (W - 1)      (-1 and 1 are the centres of the corner pixels)
//   align_corners = false: x_pix = ((x + 1) * W - 1) / 2      (-1 and 1 are the outer edges of the corner pixels)
// Zeros: taps outside the image read 0. Border: the pixel coordinate is clipped to [0, W-1] first, and, as in
// PyTorch, its derivative is 0 where it was clipped, with the border itself counted as clipped (x <= 0, x >= W-1).
// Nearest rounds half to even (std::nearbyint, as PyTorch) and has a zero grid gradient.
//
// Gradients for input and grid (pose refinement learns through the grid). Both are gathers or per-plane scatters:
// the input gradient is accumulated per (n, c) plane, serially over the output positions inside a plane; the grid
// gradient is a sum over channels per output position. No atomics; identical for any thread count.
#include <algorithm>
#include <cmath>
#include <vector>

#include "../core/instances.hpp"
#include "kernels.hpp"

namespace gatedrccb {

enum class SampleMode { Bilinear, Nearest };
enum class PaddingMode { Zeros, Border };

namespace detail {

// Pixel coordinate of a normalised one, and d(pixel)/d(normalised) (including the clip's 0 where clipped).
template <class T>
inline T grid_unnormalize(T g, int64_t size, bool align_corners, PaddingMode pm, T& dcoord) {
  T x;
  if (align_corners) {
    x = (g + T(1)) / T(2) * T(size - 1);
    dcoord = T(size - 1) / T(2);
  } else {
    x = ((g + T(1)) * T(size) - T(1)) / T(2);
    dcoord = T(size) / T(2);
  }
  if (pm == PaddingMode::Border) {
    if (x <= T(0)) {
      x = T(0);
      dcoord = T(0);
    } else if (x >= T(size - 1)) {
      x = T(size - 1);
      dcoord = T(0);
    }
  }
  return x;
}

// The (up to) four taps of a bilinear sample at pixel coordinate (x, y) in an H×W plane: flat indices (-1 when
// outside), weights, and the weights' derivatives in x and y.
template <class T>
struct BilinearTaps {
  int64_t x0, y0;  // top-left tap (-2, -2 for non-finite or far-away coordinates)
  int64_t idx[4];
  T w[4], dwx[4], dwy[4];
};

template <class T>
inline void bilinear_taps(T x, T y, int64_t H, int64_t W, BilinearTaps<T>& t) {
  const T fx = std::floor(x), fy = std::floor(y);
  // PyTorch's form: (x0 + 1 - x) and (x - x0) computed separately, not 1 - ax.
  const T ax = x - fx, ay = y - fy, bx = (fx + T(1)) - x, by = (fy + T(1)) - y;
  // Huge or NaN coordinates: every tap is outside (casting them to integers would be undefined).
  const bool finite = fx > T(-2) && fx < T(W + 1) && fy > T(-2) && fy < T(H + 1);
  const int64_t x0 = finite ? int64_t(fx) : -2, y0 = finite ? int64_t(fy) : -2;
  const int64_t xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
  t.x0 = x0, t.y0 = y0;
  t.w[0] = bx * by;
  t.w[1] = ax * by;
  t.w[2] = bx * ay;
  t.w[3] = ax * ay;
  t.dwx[0] = -by;
  t.dwx[1] = by;
  t.dwx[2] = -ay;
  t.dwx[3] = ay;
  t.dwy[0] = -bx;
  t.dwy[1] = -ax;
  t.dwy[2] = bx;
  t.dwy[3] = ax;
  for (int j = 0; j < 4; ++j)
    t.idx[j] = (xs[j] >= 0 && xs[j] < W && ys[j] >= 0 && ys[j] < H) ? ys[j] * W + xs[j] : -1;
}

// Flat index of the nearest pixel, or -1 when outside.
template <class T>
inline int64_t nearest_tap(T x, T y, int64_t H, int64_t W) {
  const T rx = std::nearbyint(x), ry = std::nearbyint(y);
  if (!(rx >= T(0) && rx < T(W) && ry >= T(0) && ry < T(H))) return -1;
  return int64_t(ry) * W + int64_t(rx);
}

}  // namespace detail

template <class T>
Tensor<T> grid_sample(const Tensor<T>& input, const Tensor<T>& grid, SampleMode mode, PaddingMode padding_mode,
                      bool align_corners) {
  GATEDRCCB_PROFILE("grid_sample");
  const Shape& is = input.shape();
  const Shape& gs = grid.shape();
  check(input.dim() == 4, "grid_sample", "input must be N×C×H×W, got ", is);
  check(grid.dim() == 4 && gs[3] == 2, "grid_sample", "grid must be N×H_out×W_out×2, got ", gs, " (input ", is, ")");
  check(gs[0] == is[0], "grid_sample", "grid ", gs, " and input ", is, " differ in batch size");
  check(is[2] > 0 && is[3] > 0, "grid_sample", "input ", is, " has an empty plane");
  const int64_t N = is[0], C = is[1], H = is[2], W = is[3], Ho = gs[1], Wo = gs[2], P = Ho * Wo;
  Tensor<T> out = Tensor<T>::empty({N, C, Ho, Wo});
  const Tensor<T> x = input.detached_contiguous(), gr = grid.detached_contiguous();

  // Pixel coordinates of grid positions [i0, i0 + m) (flat over N×P) and their derivatives (dqx, dqy may be null).
  auto coords = [align_corners, padding_mode, H, W](const T* g, int64_t i0, int64_t m, T* qx, T* qy, T* dqx, T* dqy) {
    for (int64_t i = 0; i < m; ++i) {
      T dx, dy;
      qx[i] = detail::grid_unnormalize(g[2 * (i0 + i)], W, align_corners, padding_mode, dx);
      qy[i] = detail::grid_unnormalize(g[2 * (i0 + i) + 1], H, align_corners, padding_mode, dy);
      if (dqx) dqx[i] = dx, dqy[i] = dy;
    }
  };
  {
    // Blocks of kChunk output positions of one image, every channel: the taps of a position are found once (into
    // a block-local table that stays in L1/L2) and applied to each channel's plane, instead of once per channel;
    // and a 3-channel image still splits into many blocks. Each output is the same sum as per plane (bitwise).
    constexpr int64_t kChunk = 512;
    const int64_t chunks = (P + kChunk - 1) / kChunk;
    const T* src = x.data();
    T* dst = out.data();
    parallel_for(0, N * chunks, 1, [&](int64_t b0, int64_t b1) {
      int64_t idx[kChunk][4];
      T wt[kChunk][4], qx[kChunk], qy[kChunk];
      for (int64_t blk = b0; blk < b1; ++blk) {
        const int64_t n = blk / chunks, i0 = blk % chunks * kChunk, m = std::min(P, i0 + kChunk) - i0;
        coords(gr.data(), n * P + i0, m, qx, qy, nullptr, nullptr);
        if (mode == SampleMode::Nearest) {
          for (int64_t i = 0; i < m; ++i) idx[i][0] = detail::nearest_tap(qx[i], qy[i], H, W);
        } else {
          detail::BilinearTaps<T> tp;
          for (int64_t i = 0; i < m; ++i) {
            detail::bilinear_taps(qx[i], qy[i], H, W, tp);
            for (int j = 0; j < 4; ++j) idx[i][j] = tp.idx[j], wt[i][j] = tp.w[j];
          }
        }
        for (int64_t c = 0; c < C; ++c) {
          const T* s = src + (n * C + c) * H * W;
          T* o = dst + (n * C + c) * P + i0;
          if (mode == SampleMode::Nearest) {
            for (int64_t i = 0; i < m; ++i) o[i] = idx[i][0] < 0 ? T(0) : s[idx[i][0]];
          } else {
            for (int64_t i = 0; i < m; ++i) {
              T v = T(0);
              for (int j = 0; j < 4; ++j)
                if (idx[i][j] >= 0) v += wt[i][j] * s[idx[i][j]];
              o[i] = v;
            }
          }
        }
      }
    });
  }

  if (autograd::should_record<T>({&input, &grid})) {
    Tensor<T> xs = grid.requires_grad() && mode == SampleMode::Bilinear ? x.detach() : Tensor<T>();
    autograd::record<T>(
        out, "grid_sample", {input, grid},
        [xs, gr, coords, N, C, H, W, Ho, Wo, P, mode, gs](const Tensor<T>& g, const std::vector<bool>& need) {
          // The pixel coordinates and their derivatives, N×P each (shared by every channel), found again from the
          // saved grid (both are checked against in-place writes before backward by save_versions below), so that
          // the forward allocates nothing but its output. Tensors, not vectors: their blocks come
          // from the storage cache, without zero-filling fresh pages every call.
          Tensor<T> cpx = Tensor<T>::empty({N * P}), cpy = Tensor<T>::empty({N * P}),
                    cdx = Tensor<T>::empty({N * P}), cdy = Tensor<T>::empty({N * P});
          T *px = cpx.data(), *py = cpy.data(), *dpx = cdx.data(), *dpy = cdy.data();
          parallel_for(0, N * P, 4096, [&](int64_t a, int64_t b) {
            coords(gr.data(), a, b - a, px + a, py + a, dpx + a, dpy + a);
          });
          const Tensor<T> gc = g.detached_contiguous();
          const T* go = gc.data();
          Tensor<T> gin, ggrid;
          if (need[0]) {
            gin = Tensor<T>::zeros({N, C, H, W});
            T* d = gin.data();
            // Per (n, c) plane: a serial scatter over the plane's output positions.
            parallel_for(0, N * C, 1, [&](int64_t p0, int64_t p1) {
              for (int64_t pl = p0; pl < p1; ++pl) {
                const int64_t n = pl / C;
                T* dp = d + pl * H * W;
                const T* gp = go + pl * P;
                const T* qx = px + n * P;
                const T* qy = py + n * P;
                if (mode == SampleMode::Nearest) {
                  for (int64_t i = 0; i < P; ++i) {
                    const int64_t t = detail::nearest_tap(qx[i], qy[i], H, W);
                    if (t >= 0) dp[t] += gp[i];
                  }
                } else {
                  detail::BilinearTaps<T> tp;
                  for (int64_t i = 0; i < P; ++i) {
                    detail::bilinear_taps(qx[i], qy[i], H, W, tp);
                    for (int j = 0; j < 4; ++j)
                      if (tp.idx[j] >= 0) dp[tp.idx[j]] += tp.w[j] * gp[i];
                  }
                }
              }
            });
          }
          if (need[1]) {
            ggrid = Tensor<T>::zeros(gs);
            if (mode == SampleMode::Bilinear) {
              T* d = ggrid.data();
              const T* src = xs.data();
              // Per output position: the sum over channels of g * d(sample)/d(x, y).
              parallel_for(0, N * P, 1024, [&](int64_t a, int64_t b) {
                detail::BilinearTaps<T> tp;
                for (int64_t i = a; i < b; ++i) {
                  const int64_t n = i / P, pi = i % P;
                  detail::bilinear_taps(px[size_t(i)], py[size_t(i)], H, W, tp);
                  T sx = T(0), sy = T(0);
                  for (int64_t c = 0; c < C; ++c) {
                    const T* s = src + (n * C + c) * H * W;
                    const T gv = go[(n * C + c) * P + pi];
                    T vx = T(0), vy = T(0);
                    for (int j = 0; j < 4; ++j)
                      if (tp.idx[j] >= 0) {
                        vx += tp.dwx[j] * s[tp.idx[j]];
                        vy += tp.dwy[j] * s[tp.idx[j]];
                      }
                    sx += gv * vx;
                    sy += gv * vy;
                  }
                  d[2 * i] = sx * dpx[size_t(i)];
                  d[2 * i + 1] = sy * dpy[size_t(i)];
                }
              });
            }
          }
          (void)Ho;
          (void)Wo;
          return std::vector<Tensor<T>>{gin, ggrid};
        });
    autograd::save_versions(out, {xs, gr});
  }
  return out;
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_GRID_SAMPLE_INSTANCES(X, T) \
  X Tensor<T> grid_sample<T>(const Tensor<T>&, const Tensor<T>&, SampleMode, PaddingMode, bool);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_GRID_SAMPLE_INSTANCES)
}  // namespace gatedrccb
