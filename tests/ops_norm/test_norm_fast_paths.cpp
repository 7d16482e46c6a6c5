// The norms' float fast path against a double definition written here. Float statistics and backward sums run as
// 16-lane vector sums with a scalar tail (detail::lane_sum_terms: float data summed in double, AVX builds); double
// runs the generic lane_sum, so the double gradchecks never reach it, and lengths that are multiples of 16 or below
// 16 never reach its tail after a vector body. Here every norm kind runs in float on segment lengths below 16,
// exactly 16, 17, 31, 33 and 100 (batch norm's and instance norm's H·W per plane, group norm's H·W per channel of a
// group, layer norm's normalized size), plus one length past a statistics chunk (8192), and is compared with the
// reference: the forward, the input / weight / bias gradients and batch norm's running statistics.
//
// Tolerances: the float results round a handful of times (a few 1e-7 relative to the tensor's scale); they are
// checked at 1e-5 relative plus 1e-5 · max|reference| (2e-6 for values computed in double and rounded once:
// running statistics, weight and bias gradients). Leaving one element out of a segment's statistics moves the
// output by about |x - mean| / length ≥ 1e-3 of its scale here: each case also checks that the reference with
// that one element dropped is at least 10× outside the tolerance, so the check can see the bug it is there for.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/norm.hpp>

#include "close.hpp"

namespace gr = gatedrccb;
using gr::Shape;
using TF = gr::Tensor<float>;

namespace {

std::vector<float> rand_vec(size_t n, uint64_t seed, float lo, float hi) {
  gr::Generator g(seed);
  std::vector<float> v(n);
  g.fill_uniform<float>(v.data(), int64_t(n), lo, hi);
  return v;
}

// A norm as a map from element to statistics group and affine index (-1: no affine), in long double.
struct Layout {
  std::function<int64_t(int64_t)> group, aff;
  int64_t groups = 0, naff = 0;
};

struct Ref {
  std::vector<double> y, dx, dw, db, mean, var;  // var: biased
};

// The reference forward y = (x - mean_g) / sqrt(var_g + eps) · w[a] + b[a] and its gradients for cotangent g:
//   dx = rstd (dy·w - mean_g(dy·w) - xhat · mean_g(dy·w·xhat)),  dw[a] = Σ dy·xhat,  db[a] = Σ dy.
// fixed_mean / fixed_var: use these statistics (batch norm eval) and dx = dy·w·rstd. skip: an element left out of
// the statistics (the self-check of the tolerance), -1 for none.
Ref reference(const Layout& l, const std::vector<float>& x, const std::vector<float>& g, const std::vector<float>& w,
              const std::vector<float>& b, double eps, const std::vector<double>* fixed_mean = nullptr,
              const std::vector<double>* fixed_var = nullptr, int64_t skip = -1) {
  const int64_t n = int64_t(x.size());
  Ref r;
  std::vector<long double> s(size_t(l.groups), 0), q(size_t(l.groups), 0), cnt(size_t(l.groups), 0);
  for (int64_t i = 0; i < n; ++i)
    if (i != skip) s[size_t(l.group(i))] += x[size_t(i)], cnt[size_t(l.group(i))] += 1;
  r.mean.resize(size_t(l.groups));
  r.var.resize(size_t(l.groups));
  for (int64_t k = 0; k < l.groups; ++k) r.mean[size_t(k)] = double(s[size_t(k)] / cnt[size_t(k)]);
  for (int64_t i = 0; i < n; ++i)
    if (i != skip) {
      const long double d = (long double)x[size_t(i)] - r.mean[size_t(l.group(i))];
      q[size_t(l.group(i))] += d * d;
    }
  for (int64_t k = 0; k < l.groups; ++k) r.var[size_t(k)] = double(q[size_t(k)] / cnt[size_t(k)]);
  const std::vector<double>& mean = fixed_mean ? *fixed_mean : r.mean;
  const std::vector<double>& var = fixed_var ? *fixed_var : r.var;
  auto wt = [&](int64_t i) { return l.aff(i) < 0 || w.empty() ? 1.0L : (long double)w[size_t(l.aff(i))]; };
  auto bs = [&](int64_t i) { return l.aff(i) < 0 || b.empty() ? 0.0L : (long double)b[size_t(l.aff(i))]; };
  auto rstd = [&](int64_t i) { return 1.0L / std::sqrt((long double)var[size_t(l.group(i))] + eps); };
  auto xhat = [&](int64_t i) { return ((long double)x[size_t(i)] - mean[size_t(l.group(i))]) * rstd(i); };
  r.y.resize(size_t(n));
  for (int64_t i = 0; i < n; ++i) r.y[size_t(i)] = double(xhat(i) * wt(i) + bs(i));
  if (g.empty()) return r;
  std::vector<long double> ma(size_t(l.groups), 0), mb(size_t(l.groups), 0), dw(size_t(l.naff), 0),
      db(size_t(l.naff), 0);
  for (int64_t i = 0; i < n; ++i) {
    const long double gw = g[size_t(i)] * wt(i);
    ma[size_t(l.group(i))] += gw / cnt[size_t(l.group(i))];
    mb[size_t(l.group(i))] += gw * xhat(i) / cnt[size_t(l.group(i))];
    if (l.aff(i) >= 0) {
      dw[size_t(l.aff(i))] += g[size_t(i)] * xhat(i);
      db[size_t(l.aff(i))] += g[size_t(i)];
    }
  }
  r.dx.resize(size_t(n));
  for (int64_t i = 0; i < n; ++i) {
    const long double gw = g[size_t(i)] * wt(i);
    const size_t k = size_t(l.group(i));
    r.dx[size_t(i)] = double(fixed_mean ? gw * rstd(i) : rstd(i) * (gw - ma[k] - xhat(i) * mb[k]));
  }
  r.dw.assign(dw.begin(), dw.end());
  r.db.assign(db.begin(), db.end());
  return r;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double a : v) m = std::max(m, std::abs(a));
  return m;
}
double max_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

constexpr double kRtol = 1e-5;    // results rounded to float a few times
constexpr double kRtolAcc = 2e-6;  // results accumulated in double, rounded to float once

// got (float) against want within kRtol·|want| + kRtol·max|want|.
#define CHECK_FLOAT_VS_REF(got, want, rtol) CHECK_ALL_CLOSE((got), (want), (rtol), (rtol) * max_abs(want))

// The tolerance self-check: the reference with element `skip` left out of the statistics is far outside the
// forward's tolerance.
void check_tolerance_sees_a_dropped_element(const Layout& l, const std::vector<float>& x, const std::vector<float>& w,
                                            const std::vector<float>& b, double eps, int64_t skip) {
  const Ref full = reference(l, x, {}, w, b, eps), drop = reference(l, x, {}, w, b, eps, nullptr, nullptr, skip);
  const double tol = kRtol * max_abs(full.y) * 2;  // atol + rtol·|y| at the largest |y|
  CHECK_MESSAGE(max_diff(full.y, drop.y) > 10 * tol, "dropping element " << skip << " moves y by "
                                                                          << max_diff(full.y, drop.y) << ", tol " << tol);
}

// Runs a norm in T (float: the vector sums; double: the generic lane sums) forward and backward (cotangent gv) on
// the given float values, results as double.
struct Run {
  std::vector<double> y, dx, dw, db;
};
template <class T, class Op>
Run run_norm(const Shape& xs, const std::vector<float>& xv, const std::vector<float>& gv, const Shape& ws,
             const std::vector<float>& wv, const std::vector<float>& bv, const Op& op) {
  using TT = gr::Tensor<T>;
  auto conv = [](const std::vector<float>& v) { return std::vector<T>(v.begin(), v.end()); };
  auto back = [](const TT& t) {
    const std::vector<T> v = t.to_vector();
    return std::vector<double>(v.begin(), v.end());
  };
  TT x = TT::from_vector(xs, conv(xv)).requires_grad_();
  TT w = wv.empty() ? TT() : TT::from_vector(ws, conv(wv)).requires_grad_();
  TT b = bv.empty() ? TT() : TT::from_vector(ws, conv(bv)).requires_grad_();
  TT y = op(x, w, b);
  y.backward(TT::from_vector(xs, conv(gv)));
  Run r;
  r.y = back(y);
  r.dx = back(x.grad());
  if (w.defined()) r.dw = back(w.grad());
  if (b.defined()) r.db = back(b.grad());
  return r;
}

// rtol, rtol_acc: kRtol, kRtolAcc for float; 1e-12 for double (the generic path, against the same definition).
void check_run(const Run& got, const Ref& want, bool is_float) {
  const double rtol = is_float ? kRtol : 1e-12, rtol_acc = is_float ? kRtolAcc : 1e-12;
  CHECK_FLOAT_VS_REF(got.y, want.y, rtol);
  CHECK_FLOAT_VS_REF(got.dx, want.dx, rtol);
  if (!got.dw.empty()) CHECK_FLOAT_VS_REF(got.dw, want.dw, rtol_acc);
  if (!got.db.empty()) CHECK_FLOAT_VS_REF(got.db, want.db, rtol_acc);
}

// Both precisions of one case: op(x, w, b) is a generic lambda.
template <class Op>
void check_both(const Shape& xs, const std::vector<float>& xv, const std::vector<float>& gv, const Shape& ws,
                const std::vector<float>& wv, const std::vector<float>& bv, const Op& op, const Ref& want) {
  {
    INFO("float");
    check_run(run_norm<float>(xs, xv, gv, ws, wv, bv, op), want, true);
  }
  {
    INFO("double");
    check_run(run_norm<double>(xs, xv, gv, ws, wv, bv, op), want, false);
  }
}

// Segment lengths around the 16-lane vectors: tail only, body only, body + 1, body + 15, two bodies + 1, 6 bodies + 4.
const int64_t kLens[] = {5, 16, 17, 31, 33, 100};

// A spatial shape of `len` elements: 1-D for some lengths, 2-D for the others (H·W).
Shape spatial(int64_t len) {
  if (len == 33) return {3, 11};
  if (len == 100) return {10, 10};
  if (len == 16) return {4, 4};
  return {len};
}

Shape with_spatial(Shape lead, int64_t len) {
  for (int64_t d : spatial(len)) lead.push_back(d);
  return lead;
}

}  // namespace

// The tensor type of a generic lambda's argument.
#define TT_OF(x) std::decay_t<decltype(x)>

TEST_CASE("batch_norm fast path in float (and generic in double): forward, gradients, running stats, eval") {
  uint64_t seed = 1;
  for (const int64_t S : kLens)
    for (const bool affine : {true, false}) {
      CAPTURE(S);
      CAPTURE(affine);
      const int64_t N = 2, C = 3;
      const Shape xs = with_spatial({N, C}, S);
      const auto xv = rand_vec(size_t(N * C * S), seed++, -1.f, 2.f);
      const auto gv = rand_vec(xv.size(), seed++, -1.f, 1.f);
      const auto wv = affine ? rand_vec(size_t(C), seed++, 0.5f, 1.5f) : std::vector<float>{};
      const auto bv = affine ? rand_vec(size_t(C), seed++, -1.f, 1.f) : std::vector<float>{};
      const Layout l{[=](int64_t i) { return i / S % C; }, [=](int64_t i) { return i / S % C; }, C, C};
      const float eps = 1e-3f, momentum = 0.3f;
      const Ref want = reference(l, xv, gv, wv, bv, eps);
      check_both(xs, xv, gv, {C}, wv, bv, [&](const auto& x, const auto& w, const auto& b) {
        return gr::batch_norm(x, TT_OF(x)(), TT_OF(x)(), w, b, true, momentum, eps);
      }, want);
      // The last element of the second plane (channel 1, the tail of its segment) matters at this tolerance.
      check_tolerance_sees_a_dropped_element(l, xv, wv, bv, eps, 2 * S - 1);

      // Running statistics that start away from 0 and 1: (1 - m)·old + m·stat, the unbiased variance.
      const std::vector<double> rm0{0.25, -0.5, 1.0}, rv0{2.0, 0.5, 1.5};
      std::vector<double> rm_want(static_cast<size_t>(C)), rv_want(static_cast<size_t>(C));
      const double cnt = double(N * S);
      for (int64_t c = 0; c < C; ++c) {
        rm_want[size_t(c)] = (1 - double(momentum)) * rm0[size_t(c)] + double(momentum) * want.mean[size_t(c)];
        rv_want[size_t(c)] =
            (1 - double(momentum)) * rv0[size_t(c)] + double(momentum) * want.var[size_t(c)] * cnt / (cnt - 1);
      }
      auto running = [&](auto zero) {
        using T = decltype(zero);
        using TT = gr::Tensor<T>;
        TT rm = TT::from_vector({C}, std::vector<T>(rm0.begin(), rm0.end()));
        TT rv = TT::from_vector({C}, std::vector<T>(rv0.begin(), rv0.end()));
        gr::batch_norm(TT::from_vector(xs, std::vector<T>(xv.begin(), xv.end())), rm, rv, TT(), TT(), true,
                       T(momentum), T(eps));
        const auto a = rm.to_vector(), b = rv.to_vector();
        return std::vector<std::vector<double>>{{a.begin(), a.end()}, {b.begin(), b.end()}};
      };
      const auto rf = running(0.f), rd = running(0.0);
      CHECK_ALL_CLOSE(rf[0], rm_want, kRtolAcc, 1e-7);
      CHECK_ALL_CLOSE(rf[1], rv_want, kRtolAcc, 1e-7);
      CHECK_ALL_CLOSE(rd[0], rm_want, 1e-12, 1e-15);
      CHECK_ALL_CLOSE(rd[1], rv_want, 1e-12, 1e-15);

      // Eval with fixed statistics (exact in float): dx = dy·w·rstd, and the weight and bias gradients still sum
      // dy·xhat and dy over each channel's segments (the same vector sums).
      const std::vector<double> fm{0.25, -0.5, 1.125}, fv{1.5, 0.625, 2.25};
      check_both(xs, xv, gv, {C}, wv, bv, [&](const auto& x, const auto& w, const auto& b) {
        using TT = TT_OF(x);
        using T = typename std::decay_t<decltype(x.to_vector())>::value_type;
        return gr::batch_norm(x, TT::from_vector({C}, std::vector<T>(fm.begin(), fm.end())),
                              TT::from_vector({C}, std::vector<T>(fv.begin(), fv.end())), w, b, false, momentum, eps);
      }, reference(l, xv, gv, wv, bv, eps, &fm, &fv));
    }
}

TEST_CASE("instance_norm fast path in float (and generic in double), H·W around 16") {
  uint64_t seed = 100;
  for (const int64_t S : kLens) {
    CAPTURE(S);
    const int64_t N = 2, C = 3;
    const Shape xs = with_spatial({N, C}, S);
    const auto xv = rand_vec(size_t(N * C * S), seed++, -2.f, 1.f);
    const auto gv = rand_vec(xv.size(), seed++, -1.f, 1.f);
    const Layout l{[=](int64_t i) { return i / S; }, [](int64_t) { return int64_t(-1); }, N * C, 0};
    const float eps = 1e-4f;
    check_both(xs, xv, gv, {}, {}, {}, [&](const auto& x, const auto&, const auto&) {
      return gr::instance_norm(x, eps);
    }, reference(l, xv, gv, {}, {}, eps));
    check_tolerance_sees_a_dropped_element(l, xv, {}, {}, eps, 4 * S - 1);
  }
}

TEST_CASE("group_norm fast path in float (and generic in double): H·W per channel around 16, 1 to 4 groups") {
  uint64_t seed = 200;
  for (const int64_t S : kLens)
    for (const int64_t G : {1, 2, 4}) {
      CAPTURE(S);
      CAPTURE(G);
      const int64_t N = 2, C = 4, Cg = C / G;
      const Shape xs = with_spatial({N, C}, S);
      const auto xv = rand_vec(size_t(N * C * S), seed++, -1.f, 1.5f);
      const auto gv = rand_vec(xv.size(), seed++, -1.f, 1.f);
      const bool affine = G != 4;  // G = 4 without weight and bias
      const auto wv = affine ? rand_vec(size_t(C), seed++, 0.5f, 1.5f) : std::vector<float>{};
      const auto bv = affine ? rand_vec(size_t(C), seed++, -1.f, 1.f) : std::vector<float>{};
      const Layout l{[=](int64_t i) { return i / (Cg * S); }, [=](int64_t i) { return i / S % C; }, N * G, C};
      const float eps = 1e-4f;
      check_both(xs, xv, gv, {C}, wv, bv, [&](const auto& x, const auto& w, const auto& b) {
        return gr::group_norm(x, G, w, b, eps);
      }, reference(l, xv, gv, wv, bv, eps));
      // The last element of channel 1's segment (group 0 for G <= 2, group 1 for G = 4).
      check_tolerance_sees_a_dropped_element(l, xv, wv, bv, eps, 2 * S - 1);
    }
}

TEST_CASE("layer_norm fast path in float (and generic in double): normalized sizes around 16, 1 and 2 dims") {
  uint64_t seed = 300;
  for (const int64_t K : kLens)
    for (const int which : {0, 1, 2}) {  // 0: affine over {K}; 1: plain over {K}; 2: affine over spatial(K)
      CAPTURE(K);
      CAPTURE(which);
      const Shape norm_shape = which == 2 ? spatial(K) : Shape{K};
      Shape xs{3};
      for (int64_t d : norm_shape) xs.push_back(d);
      const int64_t R = 3;
      const auto xv = rand_vec(size_t(R * K), seed++, -1.f, 2.f);
      const auto gv = rand_vec(xv.size(), seed++, -1.f, 1.f);
      const auto wv = which != 1 ? rand_vec(size_t(K), seed++, 0.5f, 1.5f) : std::vector<float>{};
      const auto bv = which != 1 ? rand_vec(size_t(K), seed++, -1.f, 1.f) : std::vector<float>{};
      const Layout l{[=](int64_t i) { return i / K; }, [=](int64_t i) { return i % K; }, R, K};
      const float eps = 1e-4f;
      check_both(xs, xv, gv, norm_shape, wv, bv, [&](const auto& x, const auto& w, const auto& b) {
        return gr::layer_norm(x, norm_shape, w, b, eps);
      }, reference(l, xv, gv, wv, bv, eps));
      check_tolerance_sees_a_dropped_element(l, xv, wv, bv, eps, 2 * K - 1);
    }
}

TEST_CASE("norms past one statistics chunk in float: a full 8192 segment and a ragged one (body + tail)") {
  // 8192 + 37 per plane / row: the second segment starts at 8192 (its affine offset too, for layer norm) and has a
  // vector body and a tail. Its last 37 values have magnitudes 10..20 (the rest -1..1), so that leaving any one of
  // them out moves the variance by ~2 % and shows at the tolerance although the segment is long. Float only (the
  // generic path's chunking is the same code).
  const int64_t L = 8192 + 37;
  auto make = [&](size_t rows, uint64_t seed) {
    auto v = rand_vec(rows * size_t(L), seed, -1.f, 1.f);
    for (size_t r = 0; r < rows; ++r)
      for (int64_t i = L - 37; i < L; ++i) {
        float& e = v[r * size_t(L) + size_t(i)];
        e = (e < 0 ? -10.f : 10.f) + 10.f * e;
      }
    return v;
  };
  const float eps = 1e-5f;
  {
    // batch norm, N = 2, C = 1: each channel gathers 2 planes of 2 segments.
    const auto xv = make(2, 400), gv = rand_vec(size_t(2 * L), 401, -1.f, 1.f);
    const std::vector<float> wv{1.25f}, bv{-0.5f};
    const Layout l{[](int64_t) { return int64_t(0); }, [](int64_t) { return int64_t(0); }, 1, 1};
    const Run got = run_norm<float>({2, 1, L}, xv, gv, {1}, wv, bv, [&](const TF& x, const TF& w, const TF& b) {
      return gr::batch_norm(x, TF(), TF(), w, b, true, 0.1f, eps);
    });
    check_run(got, reference(l, xv, gv, wv, bv, eps), true);
    check_tolerance_sees_a_dropped_element(l, xv, wv, bv, eps, L - 1);
  }
  {
    // layer norm over L, 2 rows.
    const auto xv = make(2, 402), gv = rand_vec(size_t(2 * L), 403, -1.f, 1.f);
    const auto wv = rand_vec(size_t(L), 404, 0.5f, 1.5f), bv = rand_vec(size_t(L), 405, -1.f, 1.f);
    const Layout l{[=](int64_t i) { return i / L; }, [=](int64_t i) { return i % L; }, 2, L};
    const Run got = run_norm<float>({2, L}, xv, gv, {L}, wv, bv, [&](const TF& x, const TF& w, const TF& b) {
      return gr::layer_norm(x, {L}, w, b, eps);
    });
    check_run(got, reference(l, xv, gv, wv, bv, eps), true);
    check_tolerance_sees_a_dropped_element(l, xv, wv, bv, eps, L - 1);
  }
}
