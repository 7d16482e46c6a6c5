// group_correlation: agreement with the direct oracle and with the composed reference (1e-12 relative in double,
// exact on small integers with dyadic flows), the CREStereo parity checks of docs/CRESTEREO.md, gradients of
// every input in both modes, determinism across thread counts, bad arguments.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/correlation.hpp>
#include <gatedrccb/ops/correlation_reference.hpp>

#include "corr_oracle.hpp"
#include "gradcheck.hpp"

using gatedrccb::CorrelationMode;
using gatedrccb::CorrelationWindow;
using gatedrccb::Tensor;
using TD = Tensor<double>;

namespace {

// Small integers in [-4, 4] (or multiples of 1/q in [lo, hi]) as doubles: products and sums stay exact.
TD integers(const gatedrccb::Shape& s, uint64_t seed, double lo = -4, double hi = 4, double q = 1) {
  TD t = gradcheck::uniform(s, seed, lo * q, hi * q + 1);
  double* d = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) d[i] = std::floor(d[i]) / q;
  return t;
}

using gradcheck::cast;

struct Cfg {
  CorrelationWindow w;
  int64_t groups;
  CorrelationMode mode;
  bool offsets;
};

std::vector<Cfg> configs() {
  std::vector<Cfg> cs;
  for (CorrelationWindow w : {CorrelationWindow{1, 9, 1}, CorrelationWindow{3, 3, 1}, CorrelationWindow{3, 5, 2},
                              CorrelationWindow{1, 1, 1}})
    for (int64_t g : {1, 2, 4}) {
      cs.push_back({w, g, CorrelationMode::Sample, true});
      cs.push_back({w, g, CorrelationMode::Sample, false});
      cs.push_back({w, g, CorrelationMode::WarpThenShift, false});
    }
  return cs;
}

std::string name(const Cfg& c) {
  return std::string(c.mode == CorrelationMode::Sample ? "Sample" : "WarpThenShift") + " " + std::to_string(c.w.rows) +
         "x" + std::to_string(c.w.cols) + " dil " + std::to_string(c.w.dilation) + " groups " +
         std::to_string(c.groups) + (c.offsets ? " offsets" : "");
}

}  // namespace

TEST_CASE("group_correlation agrees with the direct oracle (double 1e-13, float 1e-5)") {
  const int64_t N = 2, C = 8, H = 4, W = 6;
  uint64_t seed = 100;
  for (const Cfg& c : configs()) {
    CAPTURE(name(c));
    const bool s = c.mode == CorrelationMode::Sample;
    const int64_t K = c.w.rows * c.w.cols, Hr = s ? 5 : H, Wr = s ? 7 : W;
    TD l = gradcheck::uniform({N, C, H, W}, ++seed), r = gradcheck::uniform({N, C, Hr, Wr}, ++seed);
    TD f = gradcheck::uniform({N, 2, H, W}, ++seed, -3, 3);  // pushes many taps outside
    TD o = c.offsets ? gradcheck::uniform({N, 2 * K, H, W}, ++seed, -1.5, 1.5) : TD();
    TD want = oracle::correlation(l, r, f, o, c.w, c.groups, c.mode);
    TD got = gatedrccb::group_correlation(l, r, f, o, c.w, c.groups, c.mode);
    CHECK(got.shape() == gatedrccb::Shape{N, c.groups * K, H, W});
    CHECK(oracle::rel_err(got, want) < 1e-13);
    auto gf = gatedrccb::group_correlation(cast<float>(l), cast<float>(r), cast<float>(f), cast<float>(o), c.w,
                                           c.groups, c.mode);
    CHECK(oracle::rel_err(gf, want) < 1e-5);
  }
}

// The kernels keep whole 512-bit vectors of a group's channels in accumulators and sum the ragged rest in scalar:
// group sizes of whole vectors, of vectors plus a tail, and below one vector, for float (16 lanes) and double (8).
// Widths 18 and 32: the gradient rows are written with streaming stores only where rows are 64-byte aligned (32).
TEST_CASE("group_correlation: whole-vector groups, vectors plus a tail, more outputs than one reduction batch") {
  struct Big {
    int64_t C, groups;
    CorrelationWindow w;
  };
  uint64_t seed = 900;
  for (const Big& b : {Big{64, 2, {1, 9, 1}}, Big{76, 2, {3, 3, 1}}, Big{40, 4, {3, 5, 1}}, Big{48, 1, {1, 5, 1}}})
    for (int64_t W : {18, 32})  // NOLINT(readability-braces)
    for (auto mode : {CorrelationMode::Sample, CorrelationMode::WarpThenShift}) {
      const bool s = mode == CorrelationMode::Sample;
      const int64_t N = 1, H = 3, K = b.w.rows * b.w.cols, Hr = s ? 4 : H, Wr = s ? W - 1 : W;
      CAPTURE(W);
      CAPTURE(b.C);
      CAPTURE(b.groups);
      CAPTURE(K);
      CAPTURE(s);
      TD l = gradcheck::uniform({N, b.C, H, W}, ++seed), r = gradcheck::uniform({N, b.C, Hr, Wr}, ++seed);
      TD f = gradcheck::uniform({N, 2, H, W}, ++seed, -3, 3);
      TD o = s ? gradcheck::uniform({N, 2 * K, H, W}, ++seed, -1, 1) : TD();
      TD want = oracle::correlation(l, r, f, o, b.w, b.groups, mode);
      CHECK(oracle::rel_err(gatedrccb::group_correlation(l, r, f, o, b.w, b.groups, mode), want) < 1e-13);
      CHECK(oracle::rel_err(gatedrccb::group_correlation(cast<float>(l), cast<float>(r), cast<float>(f),
                                                         cast<float>(o), b.w, b.groups, mode),
                            want) < 1e-5);
      // Gradients of every input against the composed reference (double), and float against double.
      TD cot = gradcheck::uniform({N, b.groups * K, H, W}, ++seed);
      auto grads = [&](auto proto, bool fused) {
        using T = typename decltype(proto)::value_type;
        std::vector<Tensor<T>> xs;
        for (const TD& t : {l, r, f, o}) xs.push_back(t.defined() ? cast<T>(t).requires_grad_(true) : Tensor<T>());
        Tensor<T> y = fused ? gatedrccb::group_correlation(xs[0], xs[1], xs[2], xs[3], b.w, b.groups, mode)
                            : gatedrccb::group_correlation_reference(xs[0], xs[1], xs[2], xs[3], b.w, b.groups, mode);
        y.backward(cast<T>(cot));
        std::vector<Tensor<T>> g;
        for (auto& x : xs)
          if (x.defined()) g.push_back(x.grad());
        return g;
      };
      auto gd = grads(TD(), true), gr = grads(TD(), false);
      auto gf = grads(Tensor<float>(), true);
      REQUIRE(gd.size() == gr.size());
      for (size_t i = 0; i < gd.size(); ++i) {
        CAPTURE(i);
        CHECK(oracle::rel_err(gd[i], gr[i]) < 1e-12);
        CHECK(oracle::rel_err(gf[i], gr[i]) < 2e-5);
      }
    }
}

TEST_CASE("group_correlation equals the composed reference: 1e-12 relative, and exactly on integers") {
  const int64_t N = 2, C = 8;
  uint64_t seed = 300;
  for (const Cfg& c : configs()) {
    CAPTURE(name(c));
    const bool s = c.mode == CorrelationMode::Sample;
    const int64_t K = c.w.rows * c.w.cols;
    // H_r - 1 and W_r - 1 powers of two so the reference's normalisation round trip is exact.
    const int64_t H = s ? 4 : 5, W = s ? 6 : 9, Hr = 5, Wr = 9;
    {
      TD l = gradcheck::uniform({N, C, H, W}, ++seed), r = gradcheck::uniform({N, C, Hr, Wr}, ++seed);
      TD f = gradcheck::uniform({N, 2, H, W}, ++seed, -3, 3);
      TD o = c.offsets ? gradcheck::uniform({N, 2 * K, H, W}, ++seed, -1.5, 1.5) : TD();
      TD ref = gatedrccb::group_correlation_reference(l, r, f, o, c.w, c.groups, c.mode);
      CHECK(oracle::rel_err(gatedrccb::group_correlation(l, r, f, o, c.w, c.groups, c.mode), ref) < 1e-12);
    }
    {
      TD l = integers({N, C, H, W}, ++seed), r = integers({N, C, Hr, Wr}, ++seed);
      TD f = integers({N, 2, H, W}, ++seed, -3, 3, 4);  // quarter pixels
      TD o = c.offsets ? integers({N, 2 * K, H, W}, ++seed, -1, 1, 8) : TD();
      TD got = gatedrccb::group_correlation(l, r, f, o, c.w, c.groups, c.mode);
      CHECK(got.to_vector() == gatedrccb::group_correlation_reference(l, r, f, o, c.w, c.groups, c.mode).to_vector());
      CHECK(got.to_vector() == oracle::correlation(l, r, f, o, c.w, c.groups, c.mode).to_vector());
    }
  }
}

TEST_CASE("group_correlation gradients match the composed reference's to 1e-12") {
  const int64_t N = 1, C = 4, H = 5, W = 9;
  uint64_t seed = 500;
  for (const Cfg& c : {Cfg{{1, 9, 1}, 2, CorrelationMode::Sample, true}, Cfg{{3, 3, 1}, 4, CorrelationMode::Sample, false},
                       Cfg{{1, 9, 1}, 2, CorrelationMode::WarpThenShift, false},
                       Cfg{{3, 3, 2}, 1, CorrelationMode::WarpThenShift, false}}) {
    CAPTURE(name(c));
    const int64_t K = c.w.rows * c.w.cols;
    std::vector<TD> in{gradcheck::uniform({N, C, H, W}, ++seed), gradcheck::uniform({N, C, H, W}, ++seed),
                       gradcheck::uniform({N, 2, H, W}, ++seed, -3, 3),
                       c.offsets ? gradcheck::uniform({N, 2 * K, H, W}, ++seed, -1, 1) : TD()};
    TD cot = gradcheck::uniform({N, c.groups * K, H, W}, ++seed);
    auto grads = [&](bool fused) {
      std::vector<TD> xs;
      for (auto& t : in) xs.push_back(t.defined() ? t.clone().requires_grad_(true) : TD());
      TD y = fused ? gatedrccb::group_correlation(xs[0], xs[1], xs[2], xs[3], c.w, c.groups, c.mode)
                   : gatedrccb::group_correlation_reference(xs[0], xs[1], xs[2], xs[3], c.w, c.groups, c.mode);
      y.backward(cot);
      std::vector<TD> g;
      for (auto& x : xs)
        if (x.defined()) g.push_back(x.grad());
      return g;
    };
    auto a = grads(true), b = grads(false);
    REQUIRE(a.size() == b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      CAPTURE(i);
      CHECK(oracle::rel_err(a[i], b[i]) < 1e-12);
    }
  }
}

TEST_CASE("CREStereo §8: zero flow gives edge-replicated (WarpThenShift) and zero-bordered (Sample) shifts") {
  const int64_t N = 2, C = 8, H = 5, W = 7, G = 4, Cg = 2;
  TD l = gradcheck::uniform({N, C, H, W}, 1), r = gradcheck::uniform({N, C, H, W}, 2);
  TD zf = TD::zeros({N, 2, H, W});
  for (CorrelationWindow w : {CorrelationWindow{1, 9, 1}, CorrelationWindow{3, 3, 1}}) {
    const int64_t K = w.rows * w.cols;
    TD wts = gatedrccb::group_correlation(l, r, zf, TD(), w, G, CorrelationMode::WarpThenShift);
    TD smp = gatedrccb::group_correlation(l, r, zf, TD::zeros({N, 2 * K, H, W}), w, G, CorrelationMode::Sample);
    auto L = oracle::img(l), R = oracle::img(r), A = oracle::img(wts), B = oracle::img(smp);
    double worst = 0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t g = 0; g < G; ++g)
        for (int64_t k = 0; k < K; ++k)
          for (int64_t y = 0; y < H; ++y)
            for (int64_t x = 0; x < W; ++x) {
              const int64_t dy = k / w.cols - w.rows / 2, dx = k % w.cols - w.cols / 2;
              const int64_t cy = std::clamp<int64_t>(y + dy, 0, H - 1), cx = std::clamp<int64_t>(x + dx, 0, W - 1);
              const bool inside = cy == y + dy && cx == x + dx;
              double rep = 0, zer = 0;
              for (int64_t c = g * Cg; c < (g + 1) * Cg; ++c) {
                rep += L.at(n, c, y, x) * R.at(n, c, cy, cx);
                zer += inside ? L.at(n, c, y, x) * R.at(n, c, cy, cx) : 0;
              }
              worst = std::max(worst, std::abs(A.at(n, g * K + k, y, x) - rep / Cg));
              worst = std::max(worst, std::abs(B.at(n, g * K + k, y, x) - zer / Cg));
            }
    CHECK(worst < 1e-14);
  }
}

TEST_CASE("CREStereo §2: channel g·K + k, candidate k = (dy + rows/2)·cols + (dx + cols/2)") {
  // Right channel c is the constant c + 1 except that column x holds (c + 1) · 10^(x); left is all ones, so the
  // value at an interior pixel names both the group (mean of c + 1) and the column the candidate read.
  const int64_t C = 4, H = 3, W = 5, G = 2;
  TD l = TD::ones({1, C, H, W}), r = TD::empty({1, C, H, W});
  for (int64_t c = 0; c < C; ++c)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) r.data()[(c * H + y) * W + x] = double(c + 1) * std::pow(10.0, x) + 1000.0 * y;
  TD out = gatedrccb::group_correlation(l, r, TD::zeros({1, 2, H, W}), TD(), CorrelationWindow{3, 3, 1}, G,
                                        CorrelationMode::Sample);
  auto O = oracle::img(out);
  const int64_t y = 1, x = 2;
  for (int64_t g = 0; g < G; ++g)
    for (int64_t k = 0; k < 9; ++k) {
      const int64_t dy = k / 3 - 1, dx = k % 3 - 1;
      const double group_mean = g == 0 ? 1.5 : 3.5;  // channels {0,1} -> (1+2)/2, {2,3} -> (3+4)/2
      CHECK_CLOSE(O.at(0, g * 9 + k, y, x), group_mean * std::pow(10.0, x + dx) + 1000.0 * (y + dy), 1e-14);
    }
}

TEST_CASE("group_correlation gradients, every input, both modes") {
  using gradcheck::Case;
  std::vector<Case> cases;
  const int64_t N = 2, C = 4, H = 3, W = 4;
  uint64_t seed = 700;
  for (CorrelationWindow w : {CorrelationWindow{1, 3, 1}, CorrelationWindow{3, 3, 1}, CorrelationWindow{1, 5, 2}})
    for (int64_t g : {1, 2})
      for (int m = 0; m < 3; ++m) {
        const CorrelationMode mode = m < 2 ? CorrelationMode::Sample : CorrelationMode::WarpThenShift;
        const bool off = m == 0;
        const int64_t K = w.rows * w.cols, Hr = mode == CorrelationMode::Sample ? 4 : H;
        const int64_t Wr = mode == CorrelationMode::Sample ? 5 : W;
        std::vector<TD> in{gradcheck::uniform({N, C, H, W}, ++seed), gradcheck::uniform({N, C, Hr, Wr}, ++seed),
                           gradcheck::uniform({N, 2, H, W}, ++seed, -2.5, 2.5)};
        if (off) in.push_back(gradcheck::uniform({N, 2 * K, H, W}, ++seed, -1, 1));
        cases.push_back({name({w, g, mode, off}),
                         [w, g, mode, off](const std::vector<TD>& x) {
                           return gatedrccb::group_correlation(x[0], x[1], x[2], off ? x[3] : TD(), w, g, mode);
                         },
                         in});
      }
  gradcheck::check_all(cases);
}

TEST_CASE("group_correlation: bitwise identical for 1 and 2 threads, several blocks") {
  gatedrccb::Generator gen(9);
  const int64_t C = 64, H = 24, W = 40;
  auto l = Tensor<float>::randn({1, C, H, W}, gen), r = Tensor<float>::randn({1, C, H, W}, gen);
  auto f = Tensor<float>::randn({1, 2, H, W}, gen) * 3.0f, o = Tensor<float>::randn({1, 18, H, W}, gen);
  for (auto mode : {CorrelationMode::Sample, CorrelationMode::WarpThenShift}) {
    std::vector<float> first;
    for (int nt : {1, 2}) {
      gatedrccb::set_num_threads(nt);
      const int64_t before = gatedrccb::detail::multi_block_calls().load();
      std::vector<Tensor<float>> xs{l.clone().requires_grad_(true), r.clone().requires_grad_(true),
                                    f.clone().requires_grad_(true),
                                    mode == CorrelationMode::Sample ? o.clone().requires_grad_(true) : Tensor<float>()};
      auto y = gatedrccb::group_correlation(xs[0], xs[1], xs[2], xs[3], CorrelationWindow{1, 9, 1}, 4, mode);
      y.backward(y.detach());
      CHECK(gatedrccb::detail::multi_block_calls().load() > before);
      auto v = y.to_vector();
      for (auto& x : xs)
        if (x.defined()) {
          auto g = x.grad().to_vector();
          v.insert(v.end(), g.begin(), g.end());
        }
      if (first.empty())
        first = v;
      else
        CHECK(v == first);
    }
  }
  gatedrccb::set_num_threads(2);
}

TEST_CASE("group_correlation rejects bad arguments with the op name and shapes") {
  TD l = TD::zeros({1, 6, 4, 5}), r = TD::zeros({1, 6, 4, 5}), f = TD::zeros({1, 2, 4, 5});
  const auto S = CorrelationMode::Sample, WS = CorrelationMode::WarpThenShift;
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, f, TD(), {}, 4, S), "group_correlation:", "[1,6,4,5]",
                 "groups=4");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, TD::zeros({1, 2, 4, 4}), TD(), {}, 2, S), "group_correlation:",
                 "flow", "[1,2,4,4]", "[1,6,4,5]");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, f, TD::zeros({1, 9, 4, 5}), {}, 2, S), "group_correlation:",
                 "offsets", "[1,18,4,5]", "[1,9,4,5]");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, f, TD(), CorrelationWindow{1, 8, 1}, 2, S),
                 "group_correlation:", "odd", "1x8");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, f, TD(), CorrelationWindow{2, 3, 1}, 2, S),
                 "group_correlation:", "odd");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, f, TD::zeros({1, 18, 4, 5}), {}, 2, WS), "group_correlation:",
                 "offsets", "WarpThenShift");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, TD::zeros({1, 6, 5, 5}), f, TD(), {}, 2, WS), "group_correlation:",
                 "[1,6,5,5]");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, TD::zeros({1, 4, 4, 5}), f, TD(), {}, 2, S), "group_correlation:",
                 "[1,4,4,5]", "[1,6,4,5]");
  CHECK_GR_ERROR(gatedrccb::group_correlation(l, r, f, TD(), CorrelationWindow{1, 9, 0}, 2, S), "group_correlation:",
                 "dilation");
}
