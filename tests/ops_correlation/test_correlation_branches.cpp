// The float fast paths of the fused CREStereo correlation and of grid_sample, on shapes that reach every branch,
// against double and against independent definitions:
//  * group_correlation: group sizes below one 16-float vector, exactly one, one plus a tail, exactly four, four +
//    one + a tail (the register chunks 4/2/1 and the scalar tail); widths 1, 15, 16, 17, 20, 24 (the streaming
//    transposes' partial last tiles: H·W a multiple of 16, W not); single rows and columns; batch and groups > 1;
//    flows and offsets that put taps outside every border; both modes; more than 8192 gathered samples (several
//    blocks of the right-gradient sort). Forward: double against the loop oracle (corr_oracle.hpp), float against
//    double. Backward: float against double, and in double the adjoint identities <dL/dleft, l'> = <dout,
//    out(l', right)> and the same for right (the op is linear in each), and a directional derivative for flow
//    and offsets.
//  * grid_sample: float against double (values, input and grid gradients), the adjoint identity for the input
//    gradient (it catches a scatter that overwrites instead of adding), inputs of one row or one column, output
//    positions over several 512-position blocks, grid points on and beyond every border.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/correlation.hpp>
#include <gatedrccb/ops/grid_sample.hpp>

#include "corr_oracle.hpp"
#include "gradcheck.hpp"

using gatedrccb::CorrelationMode;
using gatedrccb::CorrelationWindow;
using gatedrccb::PaddingMode;
using gatedrccb::SampleMode;
using gatedrccb::Shape;
using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;

namespace {

using gradcheck::cast;
using gradcheck::rel_err;  // max |a - b| / max |b|, no floor
// |a - b| <= rtol · |b|
bool rel_close(double a, double b, double rtol) { return std::abs(a - b) <= rtol * std::abs(b); }
double dot(const TD& a, const TD& b) { return gradcheck::dot(a, b); }
// a + s·b
TD axpy(const TD& a, const TD& b, double s) {
  TD r = a.clone();
  for (int64_t i = 0; i < r.numel(); ++i) r.data()[i] += s * b.data()[i];
  return r;
}
// Uniform values rounded to float, so that the float and the double runs solve the same problem (their difference
// is then the arithmetic alone, not a tap that a rounded coordinate moved across a pixel boundary).
TD fl_uniform(const Shape& s, uint64_t seed, double lo = -1, double hi = 1) {
  return cast<double>(cast<float>(gradcheck::uniform(s, seed, lo, hi)));
}

struct Corr {
  std::string what;
  int64_t N, C, G, H, W, Hr, Wr;
  CorrelationWindow w;
  CorrelationMode mode;
  bool off;
};

template <class T>
Tensor<T> corr(const Corr& c, const Tensor<T>& l, const Tensor<T>& r, const Tensor<T>& f, const Tensor<T>& o) {
  return gatedrccb::group_correlation(l, r, f, o, c.w, c.G, c.mode);
}

// Output and the gradients of every defined input for cotangent cot, in T.
template <class T>
std::vector<Tensor<T>> corr_grads(const Corr& c, const std::vector<TD>& in, const TD& cot) {
  std::vector<Tensor<T>> xs;
  for (const TD& t : in) xs.push_back(t.defined() ? cast<T>(t).requires_grad_(true) : Tensor<T>());
  Tensor<T> y = corr(c, xs[0], xs[1], xs[2], xs[3]);
  y.backward(cast<T>(cot));
  std::vector<Tensor<T>> out{y.detach()};
  for (auto& x : xs)
    if (x.defined()) out.push_back(x.grad());
  return out;
}

// Smallest and largest tap coordinates (x, y) over every pixel and candidate: the sampled positions of Sample mode,
// or the warp positions p + flow(p) of WarpThenShift.
void tap_range(const Corr& c, const TD& flow, const TD& off, double& x0, double& x1, double& y0, double& y1) {
  auto F = oracle::img(flow);
  const bool s = c.mode == CorrelationMode::Sample;
  const int64_t K = s ? c.w.rows * c.w.cols : 1;
  const oracle::Img O = off.defined() ? oracle::img(off) : oracle::Img{{}, 0, 0, 0, 0};
  x0 = y0 = 1e300, x1 = y1 = -1e300;
  for (int64_t n = 0; n < c.N; ++n)
    for (int64_t y = 0; y < c.H; ++y)
      for (int64_t x = 0; x < c.W; ++x)
        for (int64_t k = 0; k < K; ++k) {
          double qx = x + F.at(n, 0, y, x), qy = y + F.at(n, 1, y, x);
          if (s) {
            qx += double((k % c.w.cols - c.w.cols / 2) * c.w.dilation);
            qy += double((k / c.w.cols - c.w.rows / 2) * c.w.dilation);
            if (c.off) qx += O.at(n, 2 * k, y, x), qy += O.at(n, 2 * k + 1, y, x);
          }
          x0 = std::min(x0, qx), x1 = std::max(x1, qx), y0 = std::min(y0, qy), y1 = std::max(y1, qy);
        }
}

}  // namespace

TEST_CASE("group_correlation fast paths: float against double, double against the oracle and its adjoints") {
  const auto S = CorrelationMode::Sample, WS = CorrelationMode::WarpThenShift;
  // Cg = C / G against the 16 float lanes: 16 = 1 vector; 85 = 4 + 1 vectors + 5; 5 < 1 vector; 21 = 1 + 5;
  // 64 = 4 vectors; 100 = 4 + 2 + 4. W·H a multiple of 16 with W not (24×2, 20×4): the streaming stores of the left
  // and right gradients write partial last tiles.
  const std::vector<Corr> cases = {
      {"1x9 offsets, Cg 16, W 24, right 4x20, batch 2", 2, 32, 2, 2, 24, 4, 20, {1, 9, 1}, S, true},
      {"3x3 dil 2, Cg 85, W 17", 1, 85, 1, 3, 17, 5, 15, {3, 3, 2}, S, false},
      {"3x3 offsets, Cg 5, one column, right one column", 1, 20, 4, 7, 1, 6, 1, {3, 3, 1}, S, true},
      {"1x5 offsets, Cg 100, one row, W 15", 2, 200, 2, 1, 15, 3, 16, {1, 5, 1}, S, true},
      {"warp 1x5, Cg 21, one row, W 16, batch 2", 2, 42, 2, 1, 16, 1, 16, {1, 5, 1}, WS, false},
      {"warp 3x3, Cg 64, W 15", 1, 128, 2, 2, 15, 2, 15, {3, 3, 1}, WS, false},
      {"warp 3x3 dil 2, Cg 5, one column, W·H 24x2", 1, 20, 4, 2, 24, 2, 24, {3, 3, 2}, WS, false},
      {"warp 1x3, one column", 2, 16, 1, 5, 1, 5, 1, {1, 3, 1}, WS, false},
      // 1 × 24 × 40 × 9 = 8640 samples: more than one 8192-sample block of the right-gradient counting sort.
      {"1x9, 8640 samples", 1, 16, 1, 24, 40, 20, 36, {1, 9, 1}, S, false},
  };
  uint64_t seed = 4000;
  for (const Corr& c : cases) {
    CAPTURE(c.what);
    const int64_t K = c.w.rows * c.w.cols;
    std::vector<TD> in{fl_uniform({c.N, c.C, c.H, c.W}, ++seed), fl_uniform({c.N, c.C, c.Hr, c.Wr}, ++seed),
                       fl_uniform({c.N, 2, c.H, c.W}, ++seed, -3, 3),
                       c.off ? fl_uniform({c.N, 2 * K, c.H, c.W}, ++seed, -1.5, 1.5) : TD()};
    {
      // One pixel's taps beyond the top-left corner and one's beyond the bottom-right, whatever the random flows.
      double* f = in[2].data();
      const int64_t P = c.H * c.W, last = P - 1;
      f[0] = -2.25, f[P] = -2.25;
      f[last] = double(c.Wr - c.W) + 2.25, f[P + last] = double(c.Hr - c.H) + 2.25;
    }
    // Taps beyond every border (all four taps outside, not only partly).
    double x0, x1, y0, y1;
    tap_range(c, in[2], in[3], x0, x1, y0, y1);
    CHECK(x0 < -1);
    CHECK(y0 < -1);
    CHECK(x1 > double(c.Wr));
    CHECK(y1 > double(c.Hr));
    const TD cot = fl_uniform({c.N, c.G * K, c.H, c.W}, ++seed);
    auto gd = corr_grads<double>(c, in, cot);
    auto gf = corr_grads<float>(c, in, cot);
    CHECK(rel_err(gd[0], oracle::correlation(in[0], in[1], in[2], in[3], c.w, c.G, c.mode)) < 1e-12);
    REQUIRE(gd.size() == gf.size());
    // Float tap coordinates are off by up to 2^-24 of their size (< W + H + W_r + H_r with the shifts), which moves
    // the bilinear weights by as much; the rest is float rounding of the sums (~1e-6 of the largest value).
    const double tol = 1e-7 * double(c.W + c.H + c.Wr + c.Hr) + 1e-6;
    const std::string names[] = {"out", "d left", "d right", "d flow", "d offsets"};
    for (size_t i = 0; i < gd.size(); ++i) {
      CAPTURE(names[i]);
      CHECK(rel_err(gf[i], gd[i]) < (i == 0 ? tol : 10 * tol));
    }
    // Linear in left and in right: the gradient is the adjoint, <dL/dx, x'> = <cot, out(x')>.
    const TD l2 = gradcheck::uniform(in[0].shape(), ++seed), r2 = gradcheck::uniform(in[1].shape(), ++seed);
    CHECK(rel_close(dot(gd[1], l2), dot(cot, corr(c, l2, in[1], in[2], in[3])), 1e-12));
    CHECK(rel_close(dot(gd[2], r2), dot(cot, corr(c, in[0], r2, in[2], in[3])), 1e-12));
    // Flow and offsets: central difference along a random direction.
    // Bilinear weights are quadratic along a line inside a cell, so the central difference is exact there; a small
    // step makes crossing a cell boundary (a kink) unlikely for every sample.
    const double h = 1e-8;
    auto fd = [&](int which, const TD& dir) {
      std::vector<TD> p = in, m = in;
      p[size_t(which)] = axpy(in[size_t(which)], dir, h);
      m[size_t(which)] = axpy(in[size_t(which)], dir, -h);
      return (dot(cot, corr(c, p[0], p[1], p[2], p[3])) - dot(cot, corr(c, m[0], m[1], m[2], m[3]))) / (2 * h);
    };
    const TD df = gradcheck::uniform(in[2].shape(), ++seed);
    CHECK(rel_close(dot(gd[3], df), fd(2, df), 1e-6));
    if (c.off) {
      const TD dof = gradcheck::uniform(in[3].shape(), ++seed);
      CHECK(rel_close(dot(gd[4], dof), fd(3, dof), 1e-6));
    }
  }
}

TEST_CASE("group_correlation: the gradient of each input alone (the backward's partial variants) equals the full run's") {
  // The backward picks kernels by which inputs need a gradient (left and flow/offsets together, flow/offsets
  // without left, left alone; the right-gradient gather; WarpThenShift's warped-map gradient for right and flow).
  const auto S = CorrelationMode::Sample, WS = CorrelationMode::WarpThenShift;
  uint64_t seed = 4500;
  for (const Corr& c : {Corr{"sample 3x3 offsets, Cg 20", 1, 40, 2, 3, 17, 4, 16, {3, 3, 1}, S, true},
                        Corr{"warp 1x5, Cg 20", 1, 40, 2, 3, 17, 3, 17, {1, 5, 1}, WS, false}}) {
    CAPTURE(c.what);
    const int64_t K = c.w.rows * c.w.cols;
    std::vector<TF> in{cast<float>(fl_uniform({c.N, c.C, c.H, c.W}, ++seed)),
                       cast<float>(fl_uniform({c.N, c.C, c.Hr, c.Wr}, ++seed)),
                       cast<float>(fl_uniform({c.N, 2, c.H, c.W}, ++seed, -3, 3)),
                       c.off ? cast<float>(fl_uniform({c.N, 2 * K, c.H, c.W}, ++seed, -1.5, 1.5)) : TF()};
    const TF cot = cast<float>(fl_uniform({c.N, c.G * K, c.H, c.W}, ++seed));
    auto grads = [&](const std::vector<bool>& need) {
      std::vector<TF> xs;
      for (size_t i = 0; i < in.size(); ++i)
        xs.push_back(in[i].defined() ? in[i].clone().requires_grad_(need[i]) : TF());
      corr(c, xs[0], xs[1], xs[2], xs[3]).backward(cot);
      std::vector<TF> g;
      for (size_t i = 0; i < xs.size(); ++i) g.push_back(xs[i].defined() && need[i] ? xs[i].grad() : TF());
      return g;
    };
    const auto full = grads({true, true, true, true});
    std::vector<std::vector<bool>> subsets = {{true, false, false, false}, {false, true, false, false},
                                              {false, false, true, false}, {true, false, true, false}};
    if (c.off) subsets.push_back({false, false, false, true}), subsets.push_back({false, false, true, true});
    for (const auto& need : subsets) {
      const auto g = grads(need);
      for (size_t i = 0; i < g.size(); ++i) {
        if (!need[i]) continue;
        CAPTURE(i);
        const std::string which = std::string(need[0] ? "l" : "") + (need[1] ? "r" : "") + (need[2] ? "f" : "") +
                                  (need[3] ? "o" : "");
        CAPTURE(which);
        REQUIRE(g[i].defined());
        CHECK(rel_err(g[i], cast<double>(full[i])) < 1e-6);
      }
    }
  }
}

TEST_CASE("grid_sample: float against double and the input gradient's adjoint, one-row/one-column inputs, borders") {
  // 23×29 = 667 output positions: a full 512-position block and a partial one per image.
  const int64_t N = 2, C = 3, Ho = 23, Wo = 29;
  uint64_t seed = 5000;
  for (const Shape& hw : {Shape{1, 17}, Shape{9, 1}, Shape{5, 16}, Shape{4, 7}}) {
    const int64_t H = hw[0], W = hw[1];
    CAPTURE(H);
    CAPTURE(W);
    const TD x = fl_uniform({N, C, H, W}, ++seed);
    TD g = fl_uniform({N, Ho, Wo, 2}, ++seed, -1.6, 1.6);
    {
      // Exactly on the borders and the centre: (±1, ±1), (0, 0), (1, 0), (0, -1), on both images.
      const double pts[][2] = {{-1, -1}, {1, 1}, {-1, 1}, {1, -1}, {0, 0}, {1, 0}, {0, -1}};
      double* d = g.data();
      for (int64_t n = 0; n < N; ++n)
        for (int i = 0; i < 7; ++i) {
          d[(n * Ho * Wo + 3 * i) * 2] = pts[i][0];
          d[(n * Ho * Wo + 3 * i) * 2 + 1] = pts[i][1];
        }
    }
    const TD cot = fl_uniform({N, C, Ho, Wo}, ++seed);
    const TD x2 = gradcheck::uniform({N, C, H, W}, ++seed);
    for (bool ac : {false, true})
      for (PaddingMode pm : {PaddingMode::Zeros, PaddingMode::Border})
        for (SampleMode m : {SampleMode::Bilinear, SampleMode::Nearest}) {
          CAPTURE(ac);
          CAPTURE(int(pm));
          CAPTURE(int(m));
          auto run = [&](auto proto) {
            using T = typename decltype(proto)::value_type;
            Tensor<T> xi = cast<T>(x).requires_grad_(true), gi = cast<T>(g).requires_grad_(true);
            Tensor<T> y = gatedrccb::grid_sample(xi, gi, m, pm, ac);
            y.backward(cast<T>(cot));
            return std::vector<Tensor<T>>{y.detach(), xi.grad(), gi.grad()};
          };
          const auto d = run(TD());
          const auto f = run(TF());
          // A float pixel coordinate is off by up to 2^-24 of its size (< H + W), so a bilinear weight by as much:
          // with values in [-1, 1], ~1.2e-7·(H + W) of the largest value; twice that as the bound.
          const double tol = 2.4e-7 * double(H + W);
          CHECK(rel_err(f[0], d[0]) < tol);
          CHECK(rel_err(f[1], d[1]) < tol);
          if (m == SampleMode::Bilinear) {
            CHECK(rel_err(f[2], d[2]) < 1e-5);
            // A one-pixel dimension with align_corners or border padding: d(pixel)/d(grid) = 0 (a constant map).
            auto gv = d[2].to_vector();
            int64_t nonzero = 0;
            for (size_t i = 0; i < gv.size(); i += 2) {
              if (W == 1 && (ac || pm == PaddingMode::Border)) nonzero += gv[i] != 0.0;
              if (H == 1 && (ac || pm == PaddingMode::Border)) nonzero += gv[i + 1] != 0.0;
            }
            CHECK(nonzero == 0);
          } else {
            int64_t nonzero = 0;  // nearest has no grid gradient
            for (double e : d[2].to_vector()) nonzero += e != 0.0;
            for (float e : f[2].to_vector()) nonzero += e != 0.0f;
            CHECK(nonzero == 0);
          }
          // The output is linear in the input: the input gradient is its adjoint.
          const double lhs = dot(d[1], x2);
          const double rhs = dot(cot, gatedrccb::grid_sample(x2, g, m, pm, ac));
          CHECK_MESSAGE(rel_close(lhs, rhs, 1e-12), lhs << " vs " << rhs);
        }
  }
}

TEST_CASE("grid_sample nearest: outputs that pick the same input pixel add their gradients") {
  // align_corners = true on a 2×2 image: x_pix = (g + 1) / 2, so grid x in [-1, 0) rounds to column 0.
  TD x = TD::from_vector({1, 1, 2, 2}, {1, 2, 3, 4}).requires_grad_(true);
  TD g = TD::from_vector({1, 1, 4, 2}, {-1, -1, -0.9, -0.95, -0.8, -1, 1, 1});  // three onto (0, 0), one onto (1, 1)
  TD y = gatedrccb::grid_sample(x, g, SampleMode::Nearest, PaddingMode::Zeros, true);
  CHECK(y.to_vector() == std::vector<double>{1, 1, 1, 4});
  y.backward(TD::from_vector({1, 1, 1, 4}, {0.5, 0.25, 2, 3}));
  CHECK(x.grad().to_vector() == std::vector<double>{2.75, 0, 0, 3});
}

TEST_CASE("grid_sample gradients on one-row and one-column inputs (double, every element)") {
  using V = std::vector<TD>;
  std::vector<gradcheck::Case> cases;
  uint64_t seed = 5100;
  for (const Shape& s : {Shape{1, 2, 1, 5}, Shape{1, 2, 4, 1}})
    for (bool ac : {false, true})
      for (PaddingMode pm : {PaddingMode::Zeros, PaddingMode::Border}) {
        const std::string name = "bilinear " + gatedrccb::shape_str(s) + (ac ? " ac" : "") +
                                 (pm == PaddingMode::Border ? " border" : " zeros");
        cases.push_back({name, [ac, pm](const V& v) { return gatedrccb::grid_sample(v[0], v[1], SampleMode::Bilinear, pm, ac); },
                         {gradcheck::uniform(s, ++seed), gradcheck::uniform({1, 3, 2, 2}, ++seed, -1.3, 1.3)}});
      }
  gradcheck::check_all(cases);
}
