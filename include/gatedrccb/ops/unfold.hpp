#pragma once
// unfold (torch.nn.functional.unfold): N×C×H×W -> N×(C·kh·kw)×L, L = H_out·W_out, row c·kh·kw + i·kw + j holding
// input(c, oh·sh - ph + i·dh, ow·sw - pw + j·dw) (zero outside). Also home of the im2col / col2im kernels that
// conv2d shares: im2col of a tile of output positions, and col2im that gathers one channel's rows back into its
// plane (each plane is written by one block only, in a fixed tap order, so the result is thread-count independent).
#include <algorithm>
#include <cstring>
#include <vector>

#include "../core/instances.hpp"
#include "../core/tensor.hpp"

namespace gatedrccb {

namespace detail {

// Geometry of a 2-d sliding window over an H×W plane.
struct Window2d {
  int64_t H = 0, W = 0;    // input plane
  int64_t kh = 1, kw = 1;  // kernel
  int64_t sh = 1, sw = 1;  // stride
  int64_t ph = 0, pw = 0;  // padding (both sides)
  int64_t dh = 1, dw = 1;  // dilation
  int64_t Ho = 0, Wo = 0;  // output plane
  int64_t taps() const { return kh * kw; }
  int64_t L() const { return Ho * Wo; }
};

// Output extent of a convolution-like window, floor mode (conv2d and unfold).
inline int64_t conv_out_size(int64_t in, int64_t k, int64_t s, int64_t p, int64_t d) {
  return (in + 2 * p - d * (k - 1) - 1) / s + 1;
}

// Range [lo, hi) of output columns ow whose input column ow·s - p + off lies in [0, W).
inline void valid_range(int64_t W, int64_t Wo, int64_t s, int64_t p, int64_t off, int64_t& lo, int64_t& hi) {
  // ow·s >= p - off  and  ow·s <= W - 1 + p - off
  const int64_t a = p - off, b = W - 1 + p - off;
  lo = a <= 0 ? 0 : (a + s - 1) / s;
  hi = b < 0 ? 0 : b / s + 1;
  lo = std::min(lo, Wo);
  hi = std::min(std::max(hi, lo), Wo);
}

// col[(c·kh + i)·kw + j][l - l0] for channels [0, nc) of x (nc planes of H×W, contiguous) and output positions
// l in [l0, l1); rows are `ldc` apart.
template <class T>
void im2col_tile(const T* x, int64_t nc, const Window2d& g, int64_t l0, int64_t l1, T* col, int64_t ldc) {
  const int64_t plane = g.H * g.W;
  for (int64_t c = 0; c < nc; ++c) {
    const T* xc = x + c * plane;
    for (int64_t i = 0; i < g.kh; ++i)
      for (int64_t j = 0; j < g.kw; ++j) {
        T* dst = col + ((c * g.kh + i) * g.kw + j) * ldc - l0;
        int64_t lo, hi;
        valid_range(g.W, g.Wo, g.sw, g.pw, j * g.dw, lo, hi);
        const int64_t coff = j * g.dw - g.pw;
        for (int64_t l = l0; l < l1;) {
          const int64_t oh = l / g.Wo, ow0 = l - oh * g.Wo;
          const int64_t ow1 = std::min(g.Wo, ow0 + (l1 - l));
          const int64_t ih = oh * g.sh - g.ph + i * g.dh;
          T* d = dst + oh * g.Wo;
          if (ih < 0 || ih >= g.H) {
            for (int64_t ow = ow0; ow < ow1; ++ow) d[ow] = T(0);
          } else {
            const T* src = xc + ih * g.W + coff;
            const int64_t a = std::max(ow0, lo), b = std::min(ow1, hi);
            for (int64_t ow = ow0; ow < std::min(ow1, a); ++ow) d[ow] = T(0);
            if (g.sw == 1) {
              if (b > a) std::memcpy(d + a, src + a, size_t(b - a) * sizeof(T));
            } else {
              for (int64_t ow = a; ow < b; ++ow) d[ow] = src[ow * g.sw];
            }
            for (int64_t ow = std::max(a, b); ow < ow1; ++ow) d[ow] = T(0);
          }
          l += ow1 - ow0;
        }
      }
  }
}

// plane (H×W) += the kh·kw rows of col scattered back, for output rows [oh0, oh1): the adjoint of im2col for one
// channel. col row r holds tap r for the positions (oh - oh0)·W_out + ow, rows `ldc` apart. Taps in row-major order,
// then output positions in order: a fixed summation order.
template <class T>
void col2im_rows(const T* col, int64_t ldc, const Window2d& g, int64_t oh0, int64_t oh1, T* plane) {
  for (int64_t i = 0; i < g.kh; ++i)
    for (int64_t j = 0; j < g.kw; ++j) {
      const T* src = col + (i * g.kw + j) * ldc - oh0 * g.Wo;
      int64_t lo, hi;
      valid_range(g.W, g.Wo, g.sw, g.pw, j * g.dw, lo, hi);
      const int64_t coff = j * g.dw - g.pw;
      for (int64_t oh = oh0; oh < oh1; ++oh) {
        const int64_t ih = oh * g.sh - g.ph + i * g.dh;
        if (ih < 0 || ih >= g.H) continue;
        T* d = plane + ih * g.W + coff;
        const T* s = src + oh * g.Wo;
        if (g.sw == 1) {
          for (int64_t ow = lo; ow < hi; ++ow) d[ow] += s[ow];
        } else {
          for (int64_t ow = lo; ow < hi; ++ow) d[ow * g.sw] += s[ow];
        }
      }
    }
}

// Validates a window op's pair arguments and returns the geometry (op names the caller in messages).
inline Window2d make_window(const char* op, const Shape& in, Int2 k, Int2 s, Int2 p, Int2 d) {
  check(k.h > 0 && k.w > 0, op, "kernel_size must be positive, got (", k.h, ",", k.w, ") for input ", in);
  check(s.h > 0 && s.w > 0, op, "stride must be positive, got (", s.h, ",", s.w, ") for input ", in);
  check(p.h >= 0 && p.w >= 0, op, "padding must be non-negative, got (", p.h, ",", p.w, ") for input ", in);
  check(d.h > 0 && d.w > 0, op, "dilation must be positive, got (", d.h, ",", d.w, ") for input ", in);
  Window2d g;
  g.H = in[in.size() - 2];
  g.W = in[in.size() - 1];
  g.kh = k.h, g.kw = k.w, g.sh = s.h, g.sw = s.w, g.ph = p.h, g.pw = p.w, g.dh = d.h, g.dw = d.w;
  g.Ho = conv_out_size(g.H, g.kh, g.sh, g.ph, g.dh);
  g.Wo = conv_out_size(g.W, g.kw, g.sw, g.pw, g.dw);
  if (g.H + 2 * g.ph < g.dh * (g.kh - 1) + 1 || g.W + 2 * g.pw < g.dw * (g.kw - 1) + 1 || g.Ho <= 0 || g.Wo <= 0)
    fail(op, "input ", in, " with padding (", p.h, ",", p.w, ") is smaller than the dilated kernel (",
         g.dh * (g.kh - 1) + 1, ",", g.dw * (g.kw - 1) + 1, ")");
  return g;
}

}  // namespace detail

// input N×C×H×W -> N×(C·kh·kw)×L.
template <class T>
Tensor<T> unfold(const Tensor<T>& input, Int2 kernel_size, Int2 dilation = 1, Int2 padding = 0, Int2 stride = 1) {
  check(input.defined(), "unfold", "input is undefined");
  check(input.dim() == 4, "unfold", "input must be 4-d N×C×H×W, got ", input.shape());
  const detail::Window2d g =
      detail::make_window("unfold", input.shape(), kernel_size, stride, padding, dilation);
  const int64_t N = input.size(0), C = input.size(1), L = g.L(), K = C * g.taps();
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, K, L});
  const T* xp = x.data();
  T* op = out.data();
  const int64_t plane = g.H * g.W;
  // One block per (n, c): it writes the kh·kw rows of that channel.
  parallel_for(0, N * C, 1, [&](int64_t b, int64_t e) {
    for (int64_t nc = b; nc < e; ++nc)
      detail::im2col_tile(xp + nc * plane, 1, g, 0, L, op + nc * g.taps() * L, L);
  });
  if (autograd::should_record<T>({&input})) {
    Shape in_shape = input.shape();
    autograd::record<T>(out, "unfold", {input}, [g, in_shape](const Tensor<T>& gout, const std::vector<bool>&) {
      Tensor<T> gc = gout.detached_contiguous();
      Tensor<T> gx = Tensor<T>::zeros(in_shape);
      const int64_t planes = in_shape[0] * in_shape[1], L = g.L(), pl = g.H * g.W;
      const T* gp = gc.data();
      T* xp = gx.data();
      parallel_for(0, planes, 1, [&](int64_t b, int64_t e) {
        for (int64_t nc = b; nc < e; ++nc) detail::col2im_rows(gp + nc * g.taps() * L, L, g, 0, g.Ho, xp + nc * pl);
      });
      return std::vector<Tensor<T>>{gx};
    });
  }
  return out;
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_UNFOLD_INSTANCES(X, T) \
  X Tensor<T> unfold<T>(const Tensor<T>&, Int2, Int2, Int2, Int2);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_UNFOLD_INSTANCES)
}  // namespace gatedrccb
