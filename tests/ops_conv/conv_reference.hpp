#pragma once
// The convolution and its input and weight gradients by their definitions in double, written independently of the
// library's kernels: the oracle of tests/ops_conv's conv2d tests; and the float/double conversions, the case of the
// kernel tests and the element-wise comparison they use.
#include <doctest/doctest.h>

#include <vector>

#include <gatedrccb/core.hpp>

#include "close.hpp"

namespace {

using RefTensor = gatedrccb::Tensor<double>;

// The same values in the other precision (an undefined tensor stays undefined).
inline gatedrccb::Tensor<float> to_float(const RefTensor& t) {
  if (!t.defined()) return gatedrccb::Tensor<float>();
  auto v = t.to_vector();
  return gatedrccb::Tensor<float>::from_vector(t.shape(), std::vector<float>(v.begin(), v.end()));
}
inline RefTensor to_double(const gatedrccb::Tensor<float>& t) {
  auto v = t.to_vector();
  return RefTensor::from_vector(t.shape(), std::vector<double>(v.begin(), v.end()));
}

// One kernel test case: input and weight shapes, a bias or none, the padding.
struct WinoCase {
  const char* name;
  gatedrccb::Shape x, w;
  bool bias;
  gatedrccb::Int2 padding;
};

// Every element of got within eps of the double reference: |got - ref| <= eps + eps·|ref|. The absolute part is
// the outputs' scale (the inputs are O(1) and fp32 rounding is absolute in the sum's terms, so an output that
// cancels to near 0 keeps an O(eps) error); reports the worst element.
inline void check_close(const std::vector<float>& got, const std::vector<double>& ref, double eps) {
  REQUIRE_ALL_CLOSE(got, ref, eps, eps);
}

struct Opt {
  gatedrccb::Int2 stride = 1, padding = 0, dilation = 1;
  int64_t groups = 1;
};

// Calls f(xi, wi, yi) for every product term x[xi]·w[wi] of output y[yi] of the convolution (cross-correlation) with
// input N×C×H×W, weight Co×Cg×kh×kw and output Ho×Wo, for every option; per output the terms come in (c, i, j) order.
template <class F>
void for_each_conv_term(const gatedrccb::Shape& xs, const gatedrccb::Shape& ws, int64_t Ho, int64_t Wo, const Opt& o,
                        const F& f) {
  const int64_t N = xs[0], C = xs[1], H = xs[2], W = xs[3];
  const int64_t Co = ws[0], Cg = ws[1], kh = ws[2], kw = ws[3], Cog = Co / o.groups;
  for (int64_t n = 0; n < N; ++n)
    for (int64_t oc = 0; oc < Co; ++oc)
      for (int64_t c = 0; c < Cg; ++c)
        for (int64_t i = 0; i < kh; ++i)
          for (int64_t j = 0; j < kw; ++j)
            for (int64_t oh = 0; oh < Ho; ++oh)
              for (int64_t ow = 0; ow < Wo; ++ow) {
                const int64_t ih = oh * o.stride.h - o.padding.h + i * o.dilation.h;
                const int64_t iw = ow * o.stride.w - o.padding.w + j * o.dilation.w;
                if (ih < 0 || ih >= H || iw < 0 || iw >= W) continue;
                f(size_t(((n * C + oc / Cog * Cg + c) * H + ih) * W + iw), size_t(((oc * Cg + c) * kh + i) * kw + j),
                  size_t(((n * Co + oc) * Ho + oh) * Wo + ow));
              }
}

// Direct definition of the convolution, written independently of the library's kernels.
inline RefTensor naive_conv(const RefTensor& x, const RefTensor& w, const RefTensor& b, const Opt& o) {
  const int64_t N = x.size(0), H = x.size(2), W = x.size(3), Co = w.size(0), kh = w.size(2), kw = w.size(3);
  const int64_t Ho = (H + 2 * o.padding.h - o.dilation.h * (kh - 1) - 1) / o.stride.h + 1;
  const int64_t Wo = (W + 2 * o.padding.w - o.dilation.w * (kw - 1) - 1) / o.stride.w + 1;
  auto xv = x.to_vector(), wv = w.to_vector();
  std::vector<double> y(size_t(N * Co * Ho * Wo), 0.0);
  if (b.defined()) {
    const auto bv = b.to_vector();
    for (size_t k = 0; k < y.size(); ++k) y[k] = bv[k / size_t(Ho * Wo) % size_t(Co)];
  }
  for_each_conv_term(x.shape(), w.shape(), Ho, Wo, o, [&](size_t xi, size_t wi, size_t yi) { y[yi] += xv[xi] * wv[wi]; });
  return RefTensor::from_vector({N, Co, Ho, Wo}, y);
}

// The weight gradient by its definition, gW[oc][c][i][j] = Σ gY[n][oc][oh][ow] · x[n][c][ih][iw], for every option.
inline std::vector<double> naive_weight_grad(const RefTensor& x, const RefTensor& gy, const gatedrccb::Shape& ws,
                                             const Opt& o) {
  auto xv = x.to_vector(), gv = gy.to_vector();
  std::vector<double> gw(size_t(gatedrccb::shape_numel(ws)), 0.0);
  for_each_conv_term(x.shape(), ws, gy.size(2), gy.size(3), o,
                     [&](size_t xi, size_t wi, size_t yi) { gw[wi] += gv[yi] * xv[xi]; });
  return gw;
}

// The input gradient by its definition, gX[n][c][ih][iw] = Σ gY[n][oc][oh][ow] · w[oc][c][i][j] over the (oh, ow, i, j)
// with ih = oh·sh - ph + i·dh, iw likewise, for every option.
inline std::vector<double> naive_input_grad(const RefTensor& gy, const RefTensor& w, const gatedrccb::Shape& xs,
                                            const Opt& o) {
  auto gv = gy.to_vector(), wv = w.to_vector();
  std::vector<double> gx(size_t(gatedrccb::shape_numel(xs)), 0.0);
  for_each_conv_term(xs, w.shape(), gy.size(2), gy.size(3), o,
                     [&](size_t xi, size_t wi, size_t yi) { gx[xi] += gv[yi] * wv[wi]; });
  return gx;
}

}  // namespace
