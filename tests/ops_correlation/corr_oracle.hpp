#pragma once
// Direct, loop-by-loop statements of docs/CRESTEREO.md's correlation and upsampling (NCHW, double, no engine ops): the
// independent oracles the fused kernels and the composed references are both checked against.
#include <cmath>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/correlation.hpp>

namespace oracle {

using gatedrccb::Tensor;

struct Img {
  std::vector<double> v;
  int64_t N, C, H, W;
  double at(int64_t n, int64_t c, int64_t y, int64_t x) const { return v[size_t(((n * C + c) * H + y) * W + x)]; }
};
template <class T>
Img img(const Tensor<T>& t) {
  auto f = t.to_vector();
  return {std::vector<double>(f.begin(), f.end()), t.size(0), t.size(1), t.size(2), t.size(3)};
}

// Bilinear sample of channel c at pixel coordinates (qx, qy), zero outside; pixel centres at integers.
inline double bilinear(const Img& r, int64_t n, int64_t c, double qx, double qy) {
  const double x0 = std::floor(qx), y0 = std::floor(qy);
  double v = 0;
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      const double xx = x0 + dx, yy = y0 + dy;
      if (xx < 0 || yy < 0 || xx > double(r.W - 1) || yy > double(r.H - 1)) continue;
      const double wx = dx ? qx - x0 : 1 - (qx - x0), wy = dy ? qy - y0 : 1 - (qy - y0);
      v += wx * wy * r.at(n, c, int64_t(yy), int64_t(xx));
    }
  return v;
}

template <class T>
Tensor<double> correlation(const Tensor<T>& left_t, const Tensor<T>& right_t, const Tensor<T>& flow_t,
                           const Tensor<T>& off_t, gatedrccb::CorrelationWindow w, int64_t G,
                           gatedrccb::CorrelationMode mode) {
  const Img L = img(left_t), R = img(right_t), F = img(flow_t);
  const bool has_off = off_t.defined();
  const Img O = has_off ? img(off_t) : Img{};
  const int64_t N = L.N, C = L.C, H = L.H, W = L.W, K = w.rows * w.cols, Cg = C / G;
  std::vector<double> out(size_t(N * G * K * H * W));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t g = 0; g < G; ++g)
      for (int64_t k = 0; k < K; ++k) {
        const int64_t dx = (k % w.cols - w.cols / 2) * w.dilation, dy = (k / w.cols - w.rows / 2) * w.dilation;
        for (int64_t y = 0; y < H; ++y)
          for (int64_t x = 0; x < W; ++x) {
            double s = 0;
            for (int64_t c = g * Cg; c < (g + 1) * Cg; ++c) {
              double r;
              if (mode == gatedrccb::CorrelationMode::Sample) {
                double qx = x + F.at(n, 0, y, x) + dx, qy = y + F.at(n, 1, y, x) + dy;
                if (has_off) qx += O.at(n, 2 * k, y, x), qy += O.at(n, 2 * k + 1, y, x);
                r = bilinear(R, n, c, qx, qy);
              } else {
                // warp at the edge-replicated shifted pixel p' = clamp(p + shift), sampled at p' + flow(p')
                const int64_t yy = std::min(std::max<int64_t>(y + dy, 0), H - 1);
                const int64_t xx = std::min(std::max<int64_t>(x + dx, 0), W - 1);
                r = bilinear(R, n, c, xx + F.at(n, 0, yy, xx), yy + F.at(n, 1, yy, xx));
              }
              s += L.at(n, c, y, x) * r;
            }
            out[size_t((((n * G + g) * K + k) * H + y) * W + x)] = s / double(Cg);
          }
      }
  return Tensor<double>::from_vector({N, G * K, H, W}, out);
}

template <class T>
Tensor<double> convex(const Tensor<T>& flow_t, const Tensor<T>& mask_t, int64_t f) {
  const Img F = img(flow_t), M = img(mask_t);
  const int64_t N = F.N, C = F.C, H = F.H, W = F.W;
  std::vector<double> out(size_t(N * C * f * H * f * W));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x)
        for (int64_t i = 0; i < f; ++i)
          for (int64_t j = 0; j < f; ++j) {
            double e[9], mx = -1e300, sum = 0;
            for (int k = 0; k < 9; ++k) mx = std::max(mx, M.at(n, k * f * f + i * f + j, y, x));
            for (int k = 0; k < 9; ++k) sum += e[k] = std::exp(M.at(n, k * f * f + i * f + j, y, x) - mx);
            for (int64_t c = 0; c < C; ++c) {
              double v = 0;
              for (int k = 0; k < 9; ++k) {
                const int64_t yy = y + k / 3 - 1, xx = x + k % 3 - 1;
                if (yy >= 0 && yy < H && xx >= 0 && xx < W) v += e[k] / sum * f * F.at(n, c, yy, xx);
              }
              out[size_t(((n * C + c) * f * H + f * y + i) * f * W + f * x + j)] = v;
            }
          }
  return Tensor<double>::from_vector({N, C, f * H, f * W}, out);
}

// max |a - b| / max(1, max |b|)
template <class A, class B>
double rel_err(const Tensor<A>& a, const Tensor<B>& b) {
  auto va = a.to_vector();
  auto vb = b.to_vector();
  double m = 1, e = 0;
  for (size_t i = 0; i < vb.size(); ++i) m = std::max(m, std::abs(double(vb[i])));
  for (size_t i = 0; i < vb.size(); ++i) {
    const double d = std::abs(double(va[i]) - double(vb[i]));
    if (!(d <= e)) e = d;  // NaN propagates into the result
  }
  if (va.size() != vb.size()) return 1e300;
  return e / m;
}

}  // namespace oracle
