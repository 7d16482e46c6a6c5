#pragma once
// The convolution and its input and weight gradients by their definitions in double, written independently of the
// library's kernels: the oracle of tests/ops_conv's conv2d tests; and the float/double conversions they use.
#include <vector>

#include <gatedrccb/core.hpp>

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

struct Opt {
  gatedrccb::Int2 stride = 1, padding = 0, dilation = 1;
  int64_t groups = 1;
};

// Direct definition of the convolution (cross-correlation), written independently of the library's kernels.
inline RefTensor naive_conv(const RefTensor& x, const RefTensor& w, const RefTensor& b, const Opt& o) {
  const int64_t N = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  const int64_t Co = w.size(0), Cg = w.size(1), kh = w.size(2), kw = w.size(3);
  const int64_t Ho = (H + 2 * o.padding.h - o.dilation.h * (kh - 1) - 1) / o.stride.h + 1;
  const int64_t Wo = (W + 2 * o.padding.w - o.dilation.w * (kw - 1) - 1) / o.stride.w + 1;
  (void)C;
  auto xv = x.to_vector(), wv = w.to_vector();
  std::vector<double> bv = b.defined() ? b.to_vector() : std::vector<double>(size_t(Co), 0.0);
  std::vector<double> y(size_t(N * Co * Ho * Wo));
  const int64_t Cog = Co / o.groups;
  for (int64_t n = 0; n < N; ++n)
    for (int64_t oc = 0; oc < Co; ++oc)
      for (int64_t oh = 0; oh < Ho; ++oh)
        for (int64_t ow = 0; ow < Wo; ++ow) {
          double s = bv[size_t(oc)];
          const int64_t grp = oc / Cog;
          for (int64_t c = 0; c < Cg; ++c)
            for (int64_t i = 0; i < kh; ++i)
              for (int64_t j = 0; j < kw; ++j) {
                const int64_t ih = oh * o.stride.h - o.padding.h + i * o.dilation.h;
                const int64_t iw = ow * o.stride.w - o.padding.w + j * o.dilation.w;
                if (ih < 0 || ih >= H || iw < 0 || iw >= W) continue;
                s += xv[size_t(((n * x.size(1) + grp * Cg + c) * H + ih) * W + iw)] *
                     wv[size_t(((oc * Cg + c) * kh + i) * kw + j)];
              }
          y[size_t(((n * Co + oc) * Ho + oh) * Wo + ow)] = s;
        }
  return RefTensor::from_vector({N, Co, Ho, Wo}, y);
}

// The weight gradient by its definition, gW[oc][c][i][j] = Σ gY[n][oc][oh][ow] · x[n][c][ih][iw], for every option.
inline std::vector<double> naive_weight_grad(const RefTensor& x, const RefTensor& gy, const gatedrccb::Shape& ws,
                                             const Opt& o) {
  const int64_t N = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3);
  const int64_t Co = ws[0], Cg = ws[1], kh = ws[2], kw = ws[3], Ho = gy.size(2), Wo = gy.size(3);
  const int64_t Cog = Co / o.groups;
  auto xv = x.to_vector(), gv = gy.to_vector();
  std::vector<double> gw(size_t(Co * Cg * kh * kw), 0.0);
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
                gw[size_t(((oc * Cg + c) * kh + i) * kw + j)] +=
                    gv[size_t(((n * Co + oc) * Ho + oh) * Wo + ow)] *
                    xv[size_t(((n * C + oc / Cog * Cg + c) * H + ih) * W + iw)];
              }
  return gw;
}

// The input gradient by its definition, gX[n][c][ih][iw] = Σ gY[n][oc][oh][ow] · w[oc][c][i][j] over the (oh, ow, i, j)
// with ih = oh·sh - ph + i·dh, iw likewise, for every option.
inline std::vector<double> naive_input_grad(const RefTensor& gy, const RefTensor& w, const gatedrccb::Shape& xs,
                                            const Opt& o) {
  const int64_t N = xs[0], C = xs[1], H = xs[2], W = xs[3];
  const int64_t Co = w.size(0), Cg = w.size(1), kh = w.size(2), kw = w.size(3), Ho = gy.size(2), Wo = gy.size(3);
  const int64_t Cog = Co / o.groups;
  auto gv = gy.to_vector(), wv = w.to_vector();
  std::vector<double> gx(size_t(N * C * H * W), 0.0);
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
                gx[size_t(((n * C + oc / Cog * Cg + c) * H + ih) * W + iw)] +=
                    gv[size_t(((n * Co + oc) * Ho + oh) * Wo + ow)] * wv[size_t(((oc * Cg + c) * kh + i) * kw + j)];
              }
  return gx;
}

}  // namespace
