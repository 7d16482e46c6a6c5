// The AVX-512 paths of max_pool2d and avg_pool2d (AVX-512 builds): bit for bit the scalar loops
// (detail::pool_avx512_enabled() off) over kernel sizes, strides (1, 2 and avg_pool2d's 4 load rows, max_pool2d's 3
// gathers), paddings, dilations, ceil_mode, count_include_pad and widths around the 16-lane vectors, on inputs full
// of ties, infinities and NaNs: the same maxima and gradient routing (the first maximum of each window, the last
// NaN), the same averages and average gradients.
// Then, on every build, per-axis geometry (kernel, stride, padding and dilation that differ between rows and columns,
// kernels wider than the 8 cached column taps): the float ops (vector paths where compiled) and their gradients
// against a double definition written here, and, in AVX-512 builds, bit for bit the scalar loops; a vertical /
// horizontal swap in either path shows there.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/pool.hpp>

#include "close.hpp"

using gatedrccb::Int2;
using TF = gatedrccb::Tensor<float>;

#if defined(__AVX512F__)
namespace {

// Values 0..4 (many ties), with -inf, +inf and NaN sprinkled in.
TF tricky(const gatedrccb::Shape& s, uint64_t seed) {
  gatedrccb::Generator gen(seed);
  std::vector<float> u(size_t(gatedrccb::shape_numel(s)));
  gen.fill_uniform<float>(u.data(), int64_t(u.size()), 0.f, 1.f);
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  for (float& v : u) {
    const float r = v;
    v = r < 0.04f ? -inf : r < 0.06f ? inf : r < 0.08f ? nan : float(int(r * 5.f));
  }
  return TF::from_vector(s, u);
}

// The same bits, except that any two NaNs match: a NaN's sign and payload come from the operand order of the
// hardware's add (inf + -inf, NaN + NaN), which the emulated AVX-512 build (GATEDRCCB_EMULATE_AVX512) does not keep.
bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (std::memcmp(&a[i], &b[i], sizeof(float)) != 0 && !(std::isnan(a[i]) && std::isnan(b[i]))) return false;
  return true;
}

// op(x) with the vector paths off, then on, each followed by a backward with cotangent gv(i) at output i: both
// outputs and both input gradients must be bitwise the same.
template <class Op, class Cot>
void check_vector_matches_scalar(const TF& x0, const Op& op, const Cot& gv) {
  std::vector<float> y[2], gx[2];
  for (int v = 0; v < 2; ++v) {
    gatedrccb::detail::pool_avx512_enabled() = v == 1;
    TF x = x0.detach().requires_grad_();
    TF out = op(x);
    std::vector<float> g(size_t(out.numel()));
    for (size_t i = 0; i < g.size(); ++i) g[i] = gv(i);
    out.backward(TF::from_vector(out.shape(), g));
    y[v] = out.to_vector(), gx[v] = x.grad().to_vector();
  }
  gatedrccb::detail::pool_avx512_enabled() = true;
  REQUIRE(same_bits(y[0], y[1]));
  REQUIRE(same_bits(gx[0], gx[1]));
}

}  // namespace

TEST_CASE("max_pool2d AVX-512: bit for bit the scalar loop, values and gradient routing") {
  uint64_t seed = 300;
  int runs = 0;
  for (const int64_t k : {1, 2, 3, 4})
    for (const int64_t s : {1, 2, 3})
      for (const int64_t dil : {1, 2})
        for (const bool ceil : {false, true})
          for (int64_t p = 0; p <= k / 2; ++p)
            for (const int64_t W : {1, 7, 16, 17, 34, 47}) {
              const int64_t H = 5 + (W % 3);
              const gatedrccb::Shape xs{2, 3, H, W};
              const int64_t need = dil * (k - 1) + 1;
              if (H + 2 * p < need || W + 2 * p < need) continue;
              const std::string geom = "k" + std::to_string(k) + " s" + std::to_string(s) + " d" +
                                       std::to_string(dil) + " p" + std::to_string(p) + (ceil ? " ceil" : "") +
                                       " W" + std::to_string(W);
              CAPTURE(geom);
              // Distinct cotangents, so that routing to a different tap changes the gradient.
              check_vector_matches_scalar(
                  tricky(xs, seed++), [&](const TF& x) { return gatedrccb::max_pool2d(x, k, s, p, dil, ceil); },
                  [](size_t i) { return float(i + 1); });
              ++runs;
            }
  CHECK(runs > 300);
}
TEST_CASE("avg_pool2d AVX-512: bit for bit the scalar loop, forward and gradient") {
  // Vector forwards for strides 1, 2 and 4 (kw <= 4), the gradient where windows do not overlap (k <= s); the
  // other geometries run the scalar loops both ways.
  uint64_t seed = 700;
  int runs = 0;
  for (const int64_t k : {1, 2, 3, 4})
    for (const int64_t s : {1, 2, 3, 4})
      for (const bool ceil : {false, true})
        for (const bool count_pad : {true, false})
          for (int64_t p = 0; p <= k / 2; ++p)
            for (const int64_t W : {1, 7, 16, 17, 34, 47, 70}) {
              const int64_t H = 5 + (W % 3);
              if (H + 2 * p < k || W + 2 * p < k) continue;
              const std::string geom = "k" + std::to_string(k) + " s" + std::to_string(s) + " p" +
                                       std::to_string(p) + (ceil ? " ceil" : "") + (count_pad ? "" : " no pad count") +
                                       " W" + std::to_string(W);
              CAPTURE(geom);
              // Random values (sums that round), and the ties, infinities and NaNs of tricky() in the second image.
              gatedrccb::Generator gen(seed);
              std::vector<float> xv = TF::rand({1, 3, H, W}, gen).to_vector(), tv = tricky({1, 3, H, W}, seed + 1).to_vector();
              xv.insert(xv.end(), tv.begin(), tv.end());
              seed += 2;
              // Cotangents of both signs (-0 among them) and sizes, so that each divides and rounds.
              check_vector_matches_scalar(
                  TF::from_vector({2, 3, H, W}, xv),
                  [&](const TF& x) { return gatedrccb::avg_pool2d(x, k, s, p, ceil, count_pad); },
                  [](size_t i) { return i % 7 == 3 ? -0.f : float(int(i % 5) - 2) * 1.37f + float(i) * 0.01f; });
              ++runs;
            }
  CHECK(runs > 500);
}
#else
TEST_CASE("pool AVX-512: not compiled in (no AVX-512)") { MESSAGE("the AVX-512 pooling kernels need AVX-512; skipped"); }
#endif

namespace {

// One pooling geometry, every parameter per axis.
struct Geom {
  int64_t kh, kw, sh, sw, ph, pw, dh, dw;
  std::string str() const {
    auto two = [](int64_t a, int64_t b) { return "(" + std::to_string(a) + "," + std::to_string(b) + ")"; };
    return "k" + two(kh, kw) + " s" + two(sh, sw) + " p" + two(ph, pw) + " d" + two(dh, dw);
  }
  bool fits(int64_t H, int64_t W) const {
    return H + 2 * ph >= dh * (kh - 1) + 1 && W + 2 * pw >= dw * (kw - 1) + 1;
  }
};

// PyTorch's output size along one axis (the last window must start inside the input or the left padding).
int64_t out_size(int64_t in, int64_t k, int64_t s, int64_t p, int64_t d, bool ceil) {
  const int64_t span = in + 2 * p - d * (k - 1) - 1;
  int64_t o = (ceil ? (span + s - 1) / s : span / s) + 1;
  if (ceil && (o - 1) * s >= in + p) --o;
  return o;
}

// The double definitions, plane by plane (planes × H × W in, planes × Ho × Wo out), with their gradients for the
// cotangent g: max routes g to the first maximum in (kernel row, kernel column) order; avg spreads g / divisor over
// the window clipped to the input, the divisor counting the padded window (clipped to the padded input) or not.
struct PoolRef {
  int64_t Ho = 0, Wo = 0;
  std::vector<double> y, gx;
};
PoolRef max_ref(const std::vector<float>& x, const std::vector<float>& g, int64_t planes, int64_t H, int64_t W,
                const Geom& q, bool ceil) {
  PoolRef r;
  r.Ho = out_size(H, q.kh, q.sh, q.ph, q.dh, ceil), r.Wo = out_size(W, q.kw, q.sw, q.pw, q.dw, ceil);
  r.y.assign(size_t(planes * r.Ho * r.Wo), 0.0);
  r.gx.assign(x.size(), 0.0);
  for (int64_t p = 0; p < planes; ++p)
    for (int64_t oh = 0; oh < r.Ho; ++oh)
      for (int64_t ow = 0; ow < r.Wo; ++ow) {
        double best = -std::numeric_limits<double>::infinity();
        int64_t at = -1;
        for (int64_t i = 0; i < q.kh; ++i)
          for (int64_t j = 0; j < q.kw; ++j) {
            const int64_t h = oh * q.sh - q.ph + i * q.dh, c = ow * q.sw - q.pw + j * q.dw;
            if (h < 0 || h >= H || c < 0 || c >= W) continue;
            const double v = x[size_t((p * H + h) * W + c)];
            if (at < 0 || v > best) best = v, at = (p * H + h) * W + c;
          }
        const int64_t o = (p * r.Ho + oh) * r.Wo + ow;
        r.y[size_t(o)] = best;
        if (at >= 0) r.gx[size_t(at)] += g[size_t(o)];
      }
  return r;
}
PoolRef avg_ref(const std::vector<float>& x, const std::vector<float>& g, int64_t planes, int64_t H, int64_t W,
                const Geom& q, bool ceil, bool count_pad) {
  PoolRef r;
  r.Ho = out_size(H, q.kh, q.sh, q.ph, 1, ceil), r.Wo = out_size(W, q.kw, q.sw, q.pw, 1, ceil);
  r.y.assign(size_t(planes * r.Ho * r.Wo), 0.0);
  r.gx.assign(x.size(), 0.0);
  for (int64_t p = 0; p < planes; ++p)
    for (int64_t oh = 0; oh < r.Ho; ++oh)
      for (int64_t ow = 0; ow < r.Wo; ++ow) {
        const int64_t h0 = oh * q.sh - q.ph, c0 = ow * q.sw - q.pw;
        const int64_t h1 = std::min(h0 + q.kh, H + q.ph), c1 = std::min(c0 + q.kw, W + q.pw);
        const int64_t a0 = std::max<int64_t>(h0, 0), a1 = std::min(h1, H), b0 = std::max<int64_t>(c0, 0),
                      b1 = std::min(c1, W);
        const double div = double(count_pad ? (h1 - h0) * (c1 - c0) : (a1 - a0) * (b1 - b0));
        const int64_t o = (p * r.Ho + oh) * r.Wo + ow;
        double s = 0;
        for (int64_t h = a0; h < a1; ++h)
          for (int64_t c = b0; c < b1; ++c) s += x[size_t((p * H + h) * W + c)], r.gx[size_t((p * H + h) * W + c)] += g[size_t(o)] / div;
        r.y[size_t(o)] = s / div;
      }
  return r;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double a : v)
    if (std::isfinite(a)) m = std::max(m, std::abs(a));
  return m;
}

// The float op with random values (no ties) and cotangents, forward and backward, against the definition: maxima
// exactly, their gradients within the rounding of a float sum of at most kh·kw cotangents, averages and their
// gradients within 2e-6 relative plus 2e-6 of the largest value (a sum of at most 27 float terms and one division;
// a wrong or missing tap moves a value by ~0.05 or more: values in [0, 1), windows of at most 27 taps).
template <class Op>
void check_against_definition(const gatedrccb::Shape& xs, uint64_t seed, const Op& op, bool is_max, const Geom& q,
                              bool ceil, bool count_pad) {
  gatedrccb::Generator gen(seed);
  const int64_t H = xs[2], W = xs[3], planes = xs[0] * xs[1];
  const std::vector<float> xv = TF::rand(xs, gen).to_vector();
  TF x = TF::from_vector(xs, xv).requires_grad_();
  TF y = op(x);
  const std::vector<float> gv = TF::rand(y.shape(), gen).to_vector();
  const PoolRef want = is_max ? max_ref(xv, gv, planes, H, W, q, ceil) : avg_ref(xv, gv, planes, H, W, q, ceil, count_pad);
  REQUIRE(y.shape() == gatedrccb::Shape{xs[0], xs[1], want.Ho, want.Wo});
  y.backward(TF::from_vector(y.shape(), gv));
  if (is_max)
    CHECK_ALL_CLOSE(y.to_vector(), want.y, 0.0, 0.0);
  else
    CHECK_ALL_CLOSE(y.to_vector(), want.y, 2e-6, 2e-6 * max_abs(want.y));
  CHECK_ALL_CLOSE(x.grad().to_vector(), want.gx, 2e-6, 2e-6 * max_abs(want.gx));
}

}  // namespace

TEST_CASE("max_pool2d with per-axis kernel, stride, padding, dilation in float: a double definition, vector = scalar") {
  // Unequal values per axis (so that a row/column swap of any of them shows), the gather path (sw = 3) and kernels
  // wider than the 8 cached column taps (kw 9 and 10, whose far taps are set up per use).
  const Geom geoms[] = {
      {3, 2, 1, 2, 1, 0, 1, 1}, {2, 3, 2, 1, 0, 1, 1, 1}, {3, 3, 1, 1, 1, 1, 2, 1}, {3, 3, 2, 1, 1, 0, 1, 2},
      {1, 3, 3, 1, 0, 1, 1, 1}, {3, 1, 1, 3, 1, 0, 1, 1}, {2, 9, 1, 2, 1, 4, 1, 1}, {3, 10, 2, 1, 0, 5, 1, 1},
      {4, 2, 3, 2, 2, 1, 1, 2}, {2, 4, 1, 3, 0, 2, 2, 1},
  };
  uint64_t seed = 900;
  int runs = 0;
  for (const Geom& q : geoms)
    for (const bool ceil : {false, true})
      for (const int64_t W : {1, 7, 16, 17, 33}) {
        const int64_t H = 6 + (W % 4);
        if (!q.fits(H, W)) continue;
        CAPTURE(q.str());
        CAPTURE(ceil);
        CAPTURE(W);
        const gatedrccb::Shape xs{2, 2, H, W};
        auto op = [&](const TF& x) {
          return gatedrccb::max_pool2d(x, Int2(q.kh, q.kw), Int2(q.sh, q.sw), Int2(q.ph, q.pw), Int2(q.dh, q.dw), ceil);
        };
        check_against_definition(xs, seed++, op, true, q, ceil, false);
#if defined(__AVX512F__)
        check_vector_matches_scalar(tricky(xs, seed++), op, [](size_t i) { return float(i + 1); });
#endif
        ++runs;
      }
  CHECK(runs == 96);  // the geometry × width × ceil combinations whose window fits the padded input
}

TEST_CASE("avg_pool2d with per-axis kernel, stride, padding in float: a double definition, vector = scalar") {
  // Each vector path with unequal row/column parameters: strides 1 and 2 (row loads), 4 (deinterleaved loads) with
  // sh != 4 and sh = 4 with sw = 3 (which must not take it), the non-overlapping gradient with kh <= sh, kw <= sw and
  // ph != pw (with sw = 3 at W = 33, where the third 16-column chunk's first window moves with the padding), the
  // overlapping one where kw > sw although kw <= sh, and a kernel 9 wide.
  const Geom geoms[] = {
      {3, 2, 1, 2, 1, 0, 1, 1}, {2, 3, 2, 1, 0, 1, 1, 1}, {2, 2, 1, 4, 1, 0, 1, 1}, {2, 3, 4, 4, 1, 0, 1, 1},
      {1, 3, 2, 4, 0, 1, 1, 1}, {3, 2, 4, 3, 1, 1, 1, 1}, {2, 3, 3, 2, 1, 1, 1, 1}, {2, 9, 1, 2, 1, 4, 1, 1},
      {3, 1, 2, 1, 1, 0, 1, 1}, {2, 2, 2, 2, 0, 1, 1, 1}, {3, 2, 3, 2, 0, 1, 1, 1}, {2, 3, 3, 3, 1, 0, 1, 1},
  };
  uint64_t seed = 1300;
  int runs = 0;
  for (const Geom& q : geoms)
    for (const bool ceil : {false, true})
      for (const bool count_pad : {true, false})
        for (const int64_t W : {1, 7, 16, 17, 33}) {
          const int64_t H = 6 + (W % 4);
          if (!q.fits(H, W)) continue;
          CAPTURE(q.str());
          CAPTURE(ceil);
          CAPTURE(count_pad);
          CAPTURE(W);
          const gatedrccb::Shape xs{2, 2, H, W};
          auto op = [&](const TF& x) {
            return gatedrccb::avg_pool2d(x, Int2(q.kh, q.kw), Int2(q.sh, q.sw), Int2(q.ph, q.pw), ceil, count_pad);
          };
          check_against_definition(xs, seed++, op, false, q, ceil, count_pad);
#if defined(__AVX512F__)
          gatedrccb::Generator gen(seed++);
          check_vector_matches_scalar(
              TF::rand(xs, gen), op,
              [](size_t i) { return i % 7 == 3 ? -0.f : float(int(i % 5) - 2) * 1.37f + float(i) * 0.01f; });
#endif
          ++runs;
        }
  CHECK(runs == 224);
}

