// The reductions' fast kernels in float against double definitions written here: reduce_dims_fast (the 8-lane
// contiguous runs with their tails, the kept-last column blocks of 4096, every subset of dims, keepdim), the blocked
// full sums' tails, the broadcast gradients of sum / mean (keepdim or not, square shapes where a wrong axis still has
// the right size) and of broadcasting arithmetic through sum_to_shape, and softmax / log_softmax (inner chunks of 64,
// lines of large negative values).
//
// Tolerances: sums accumulate in double and are rounded to float once, so 1e-6 relative (16 float ulps) plus a
// negligible absolute term; a dropped or repeated element moves a sum of values in [-1, 1) by ~0.5, far outside it.
// Maxima are exact. Softmax rounds exp in float: 2e-6 relative, and 1e-6 absolute for log_softmax near 0.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/softmax.hpp>

#include "close.hpp"

namespace gr = gatedrccb;
using gr::Shape;
using TF = gr::Tensor<float>;

namespace {

std::vector<float> rand_vec(size_t n, uint64_t seed, float lo = -1.f, float hi = 1.f) {
  gr::Generator g(seed);
  std::vector<float> v(n);
  if (n) g.fill_uniform<float>(v.data(), int64_t(n), lo, hi);
  return v;
}

// Row-major index of element i's output when the flagged dims are reduced (kept as size 1).
int64_t out_index(int64_t i, const Shape& sh, const std::vector<bool>& red) {
  int64_t o = 0, mult = 1;
  for (int64_t d = int64_t(sh.size()) - 1; d >= 0; --d) {
    const int64_t idx = i % sh[size_t(d)];
    i /= sh[size_t(d)];
    if (!red[size_t(d)]) {
      o += idx * mult;
      mult *= sh[size_t(d)];
    }
  }
  return o;
}

enum class Op { Sum, Mean, Max };

std::vector<double> reference(const std::vector<float>& x, const Shape& sh, const std::vector<bool>& red, Op op) {
  int64_t nout = 1, cnt = 1;
  for (size_t d = 0; d < sh.size(); ++d) (red[d] ? cnt : nout) *= sh[d];
  std::vector<long double> acc(size_t(nout), op == Op::Max ? -INFINITY : 0.0L);
  for (int64_t i = 0; i < int64_t(x.size()); ++i) {
    long double& a = acc[size_t(out_index(i, sh, red))];
    a = op == Op::Max ? std::max(a, (long double)x[size_t(i)]) : a + x[size_t(i)];
  }
  std::vector<double> r(acc.size());
  for (size_t j = 0; j < r.size(); ++j) r[j] = double(op == Op::Mean ? acc[j] / cnt : acc[j]);
  return r;
}

std::vector<int64_t> dims_of(const std::vector<bool>& red) {
  std::vector<int64_t> d;
  for (size_t i = 0; i < red.size(); ++i)
    if (red[i]) d.push_back(int64_t(i));
  return d;
}

Shape out_shape(const Shape& sh, const std::vector<bool>& red, bool keepdim) {
  Shape o;
  for (size_t d = 0; d < sh.size(); ++d)
    if (!red[d]) o.push_back(sh[d]);
    else if (keepdim) o.push_back(1);
  return o;
}

std::string red_str(const std::vector<bool>& red) {
  std::string s;
  for (bool r : red) s += r ? 'r' : 'k';
  return s;
}

}  // namespace

TEST_CASE("sum, mean, amax over every subset of dims in float: ragged runs, column blocks past 4096, keepdim") {
  // Contiguous reduced runs of 19 (8-lane body + 3), 33·2 = 66, 100, 37 and below 8, a 1-wide dim, and a kept last
  // group of 4100 / 4200 columns (two column blocks, the second one ragged).
  const Shape shapes[] = {{3, 5, 19}, {2, 37, 3}, {4, 1, 33, 2}, {17}, {5, 100}, {3, 4100}, {2, 3, 4200}};
  uint64_t seed = 1;
  for (const Shape& sh : shapes) {
    const int nd = int(sh.size());
    const auto xv = rand_vec(size_t(gr::shape_numel(sh)), seed++);
    const TF x = TF::from_vector(sh, xv);
    for (int mask = 1; mask < (1 << nd); ++mask) {
      std::vector<bool> red(static_cast<size_t>(nd));
      for (int d = 0; d < nd; ++d) red[size_t(d)] = (mask >> d) & 1;
      const bool keepdim = mask % 2 == 0;
      const auto dims = dims_of(red);
      CAPTURE(gr::shape_str(sh));
      CAPTURE(red_str(red));
      const TF s = gr::sum(x, dims, keepdim), m = gr::mean(x, dims, keepdim), a = gr::amax(x, dims, keepdim);
      CHECK(s.shape() == out_shape(sh, red, keepdim));
      CHECK(m.shape() == s.shape());
      CHECK(a.shape() == s.shape());
      CHECK_ALL_CLOSE(s.to_vector(), reference(xv, sh, red, Op::Sum), 1e-6, 1e-12);
      CHECK_ALL_CLOSE(m.to_vector(), reference(xv, sh, red, Op::Mean), 1e-6, 1e-12);
      CHECK_ALL_CLOSE(a.to_vector(), reference(xv, sh, red, Op::Max), 0.0, 0.0);
    }
  }
}

TEST_CASE("full sum, mean and norm in float: block tails below, at and above the 8 lanes, several blocks") {
  for (const int64_t n : {int64_t(5), int64_t(8), int64_t(9), int64_t(15), int64_t(16), int64_t(23), int64_t(8192 + 13),
                          int64_t(3 * 8192 + 7)}) {
    CAPTURE(n);
    const auto xv = rand_vec(size_t(n), uint64_t(50 + n), -1.f, 2.f);
    long double s = 0, q = 0;
    for (float v : xv) s += v, q += (long double)v * v;
    const TF x = TF::from_vector({n}, xv);
    CHECK_CLOSE_ABS(gr::sum(x).item(), double(s), 1e-6, 1e-12);
    CHECK_CLOSE_ABS(gr::mean(x).item(), double(s / n), 1e-6, 1e-12);
    CHECK_CLOSE(gr::norm(x).item(), double(std::sqrt(q)), 1e-6);
  }
}

TEST_CASE("sum and mean gradients in float broadcast the cotangent back along the reduced dims (keepdim or not)") {
  // Square shapes: a cotangent broadcast along the wrong axis has the right size there.
  const Shape shapes[] = {{4, 4}, {3, 3, 3}, {2, 5, 19}};
  uint64_t seed = 100;
  for (const Shape& sh : shapes) {
    const int nd = int(sh.size());
    for (int mask = 1; mask < (1 << nd); ++mask)
      for (const bool keepdim : {false, true})
        for (const bool mean : {false, true}) {
          std::vector<bool> red(static_cast<size_t>(nd));
          int64_t cnt = 1;
          for (int d = 0; d < nd; ++d) {
            red[size_t(d)] = (mask >> d) & 1;
            if (red[size_t(d)]) cnt *= sh[size_t(d)];
          }
          CAPTURE(gr::shape_str(sh));
          CAPTURE(red_str(red));
          CAPTURE(keepdim);
          CAPTURE(mean);
          TF x = TF::from_vector(sh, rand_vec(size_t(gr::shape_numel(sh)), seed++)).requires_grad_();
          const TF y = mean ? gr::mean(x, dims_of(red), keepdim) : gr::sum(x, dims_of(red), keepdim);
          const auto gv = rand_vec(size_t(y.numel()), seed++);
          y.backward(TF::from_vector(y.shape(), gv));
          const auto got = x.grad().to_vector();
          std::vector<double> want(got.size());
          for (int64_t i = 0; i < int64_t(want.size()); ++i)
            want[size_t(i)] = double(gv[size_t(out_index(i, sh, red))]) / (mean ? double(cnt) : 1.0);
          CHECK_ALL_CLOSE(got, want, mean ? 1e-6 : 0.0, 0.0);  // sum: the cotangent itself
        }
  }
}

TEST_CASE("sum_to_shape in float, and the gradients of broadcasting add and mul, against double sums") {
  const Shape gs{2, 3, 5};
  const auto gv = rand_vec(30, 200), xv = rand_vec(30, 201);
  const TF g = TF::from_vector(gs, gv);
  // Target shapes: leading dims dropped, inner / middle / outer dims of size 1, the last dim broadcast, a scalar.
  const Shape targets[] = {{3, 1}, {5}, {1, 3, 5}, {2, 1, 1}, {1}, {2, 3, 1}, {3, 5}, {2, 1, 5}, {}};
  for (const Shape& t : targets) {
    CAPTURE(gr::shape_str(t));
    // Dims of gs summed: the leading ones t does not have and those where t has size 1.
    std::vector<bool> red(3);
    for (int d = 0; d < 3; ++d) {
      const int td = d - (3 - int(t.size()));
      red[size_t(d)] = td < 0 || t[size_t(td)] == 1;
    }
    const auto want = reference(gv, gs, red, Op::Sum);
    const TF r = gr::detail::sum_to_shape(g, t);
    CHECK(r.shape() == t);
    CHECK_ALL_CLOSE(r.to_vector(), want, 1e-6, 1e-12);
    // Through add and mul: d(x + b)/db = sum_to_shape(g); d(x * b)/db = sum_to_shape(g·x); dx = g, g·b broadcast.
    std::vector<float> bv = rand_vec(size_t(gr::shape_numel(t)), 202);
    TF b = TF::from_vector(t, bv).requires_grad_(), x = TF::from_vector(gs, xv).requires_grad_();
    (x + b).backward(g);
    CHECK_ALL_CLOSE(b.grad().to_vector(), want, 1e-6, 1e-12);
    CHECK(x.grad().to_vector() == gv);
    TF b2 = TF::from_vector(t, bv).requires_grad_(), x2 = TF::from_vector(gs, xv).requires_grad_();
    (x2 * b2).backward(g);
    std::vector<float> gx(30);
    for (size_t i = 0; i < 30; ++i) gx[i] = gv[i] * xv[i];  // exactly as the kernel rounds it
    CHECK_ALL_CLOSE(b2.grad().to_vector(), reference(gx, gs, red, Op::Sum), 1e-6, 1e-12);
    std::vector<double> gxw(30);
    for (int64_t i = 0; i < 30; ++i) gxw[size_t(i)] = double(gv[size_t(i)]) * bv[size_t(out_index(i, gs, red))];
    CHECK_ALL_CLOSE(x2.grad().to_vector(), gxw, 1e-7, 0.0);
  }
}

TEST_CASE("softmax and log_softmax in float against long double, across 64-wide inner chunks, large negative lines") {
  const Shape sh{3, 5, 70};
  for (const float offset : {0.f, -1000.f})
    for (int64_t d = 0; d < 3; ++d)
      for (const bool log : {false, true}) {
        CAPTURE(offset);
        CAPTURE(d);
        CAPTURE(log);
        const auto xv = rand_vec(1050, uint64_t(300 + d), offset - 5.f, offset + 5.f);
        const auto gv = rand_vec(1050, uint64_t(310 + d));
        TF x = TF::from_vector(sh, xv).requires_grad_();
        const TF y = log ? gr::log_softmax(x, d) : gr::softmax(x, d);
        y.backward(TF::from_vector(sh, gv));
        // Lines along d: outer × n × inner.
        int64_t outer = 1, inner = 1;
        for (int64_t i = 0; i < d; ++i) outer *= sh[size_t(i)];
        for (int64_t i = d + 1; i < 3; ++i) inner *= sh[size_t(i)];
        const int64_t n = sh[size_t(d)];
        std::vector<double> want(1050), dwant(1050);
        for (int64_t o = 0; o < outer; ++o)
          for (int64_t i = 0; i < inner; ++i) {
            auto at = [&](int64_t j) { return size_t((o * n + j) * inner + i); };
            long double mx = -INFINITY, s = 0, sg = 0, sgy = 0;
            for (int64_t j = 0; j < n; ++j) mx = std::max(mx, (long double)xv[at(j)]);
            for (int64_t j = 0; j < n; ++j) s += std::exp((long double)xv[at(j)] - mx);
            for (int64_t j = 0; j < n; ++j) {
              const long double p = std::exp((long double)xv[at(j)] - mx) / s;
              sg += gv[at(j)];
              sgy += gv[at(j)] * p;
            }
            for (int64_t j = 0; j < n; ++j) {
              const long double z = (long double)xv[at(j)] - mx, p = std::exp(z) / s;
              want[at(j)] = double(log ? z - std::log(s) : p);
              dwant[at(j)] = double(log ? gv[at(j)] - p * sg : p * (gv[at(j)] - sgy));
            }
          }
        CHECK_ALL_CLOSE(y.to_vector(), want, 2e-6, log ? 1e-6 : 0.0);
        double gmax = 0;
        for (double v : dwant) gmax = std::max(gmax, std::abs(v));
        CHECK_ALL_CLOSE(x.grad().to_vector(), dwant, 1e-5, 1e-6 * gmax);
      }
}
