// conv2d's fp32 fast paths against the definition in double, on the shapes that reach each of their branches:
// unequal padding, stride and dilation per axis, ragged output rows (below, at and above one 16-lane vector and
// the 64-column chunks), one output row or column, a batch, channel multipliers and groups, channel chunks, tiles,
// inner sizes past one K chunk. Forward, input gradient, weight gradient and bias gradient, each with the AVX-512
// kernels on and off (the knob: the portable kernels), so both are held to the same bound; with them on, bitwise
// the same results on 1 thread as on the suite's 2.
//
// The bound (check_fp32): the inputs are exact floats, so each reference element r = Σ t_k is exact in double up to
// its own rounding, and any fp32 evaluation of it, in any order or blocking (FMA or not, lane sums, partial sums
// added later), is within γ_n · Σ|t_k| of r, γ_n = n·u / (1 - n·u), u = 2^-24, n the number of terms (the bias
// counted as one). Per element and relative to that element's own magnitude: an output that cancels to nearly 0
// keeps a tolerance of its terms' size, an output whose terms are all 0 (padding only) must be exact. A dropped,
// doubled or misplaced term changes an element by that term, about Σ|t| / n: well above γ_n · Σ|t| (n·u < 1e-4
// here). (The Winograd paths transform their operands and are not held to this bound; test_conv2d_winograd*.cpp
// checks them. No case here reaches them: asserted per case.)
//
// Which kernel ran: in AVX-512 builds every case asserts the dispatch conditions it is meant to meet, and compares
// the op's results bitwise with the intended kernel called directly. In other builds the same cases run the
// portable fp32 kernels against the same bound.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/conv2d.hpp>

#include "conv_reference.hpp"
#include "gradcheck.hpp"

using gatedrccb::Int2;
using gatedrccb::Shape;
using TD = gatedrccb::Tensor<double>;
using TF = gatedrccb::Tensor<float>;
namespace d = gatedrccb::detail;
namespace k = gatedrccb::kernels;

namespace {

// Uniform values in [-1, 1] rounded to float: the double reference then sees exactly the fp32 kernels' inputs.
TD float_exact(const Shape& s, uint64_t seed) { return to_double(to_float(gradcheck::uniform(s, seed))); }

// The output shape of a case.
Shape out_shape(const Shape& x, const Shape& w, const Opt& o) {
  return {x[0], w[0], d::conv_out_size(x[2], w[2], o.stride.h, o.padding.h, o.dilation.h),
          d::conv_out_size(x[3], w[3], o.stride.w, o.padding.w, o.dilation.w)};
}

// One reference quantity: values, magnitudes Σ|t| and term counts per element.
struct RefSum {
  std::vector<double> v, mag;
  std::vector<int64_t> n;
  explicit RefSum(size_t size = 0) : v(size, 0.0), mag(size, 0.0), n(size, 0) {}
  void add(size_t i, double t) {
    v[i] += t;
    mag[i] += std::fabs(t);
    ++n[i];
  }
};

// y, gX, gW and gB of one case by their definitions (for_each_conv_term, conv_reference.hpp), in one pass.
struct ConvRefs {
  RefSum y, gx, gw, gb;
};
ConvRefs conv_refs(const TD& x, const TD& w, const TD& b, const TD& gy, const Opt& o) {
  const auto xv = x.to_vector(), wv = w.to_vector(), gv = gy.to_vector();
  const int64_t Co = w.size(0), L = gy.size(2) * gy.size(3);
  ConvRefs r{RefSum(gv.size()), RefSum(xv.size()), RefSum(wv.size()), RefSum(size_t(Co))};
  if (b.defined()) {
    const auto bv = b.to_vector();
    for (size_t k = 0; k < gv.size(); ++k) r.y.add(k, bv[k / size_t(L) % size_t(Co)]);
  }
  for_each_conv_term(x.shape(), w.shape(), gy.size(2), gy.size(3), o, [&](size_t xi, size_t wi, size_t yi) {
    r.y.add(yi, xv[xi] * wv[wi]);
    r.gx.add(xi, gv[yi] * wv[wi]);
    r.gw.add(wi, gv[yi] * xv[xi]);
  });
  for (size_t k = 0; k < gv.size(); ++k) r.gb.add(k / size_t(L) % size_t(Co), gv[k]);
  return r;
}

// Every element of got within the fp32 rounding bound of its sum (see the top of the file); reports how many are
// out and the worst one (value, reference, tolerance).
void check_fp32(const char* what, const std::vector<float>& got, const RefSum& ref) {
  REQUIRE(got.size() == ref.v.size());
  const double u = std::ldexp(1.0, -24), ud = std::ldexp(1.0, -53);
  size_t bad = 0, worst = 0;
  double worst_ratio = -1;
  for (size_t i = 0; i < got.size(); ++i) {
    const double n = double(ref.n[i]) + 1;  // + 1: the double reference's own rounding, and slack for one more
    const double tol = (n * u / (1 - n * u) + n * ud) * ref.mag[i];
    const double err = std::fabs(double(got[i]) - ref.v[i]);
    const double ratio = err <= tol ? (tol > 0 ? err / tol : 0) : (std::isnan(err) ? 1e300 : tol > 0 ? err / tol : 1e299);
    if (!(err <= tol)) ++bad;
    if (ratio > worst_ratio) worst_ratio = ratio, worst = i;
  }
  const double n = double(ref.n[worst]) + 1;
  CHECK_MESSAGE(bad == 0, what << ": " << bad << " of " << got.size() << " elements outside the fp32 bound; worst ["
                               << worst << "] got " << double(got[worst]) << ", definition " << ref.v[worst]
                               << ", tolerance " << (n * u / (1 - n * u) + n * ud) * ref.mag[worst] << " ("
                               << ref.n[worst] << " terms, magnitude " << ref.mag[worst] << ")");
}

// The kernels a case is meant to reach (AVX-512 builds).
enum class Fwd { DwAvx, DwPortable, Implicit, Panels };
enum class Bin { DwAvx, DwPortable, AsForward, Phased, General };
enum class Wg { Dw3x3, DwPortable, Outer };

struct Case {
  const char* name;
  Shape x, w;
  bool bias;
  Opt o;
  Fwd fwd;
  Bin bin;
  Wg wg;
  int64_t tile = 0;  // conv_tile_target() knob for the case (0: default tiles)
};

struct Results {
  std::vector<float> y, gx, gw, gb;
};

Results run_op(const TD& xd, const TD& wd, const TD& bd, const TD& gyd, const Opt& o) {
  TF x = to_float(xd).requires_grad_(), w = to_float(wd).requires_grad_();
  TF b = bd.defined() ? to_float(bd).requires_grad_() : TF();
  TF y = gatedrccb::conv2d(x, w, b, o.stride, o.padding, o.dilation, o.groups);
  y.backward(to_float(gyd));
  return {y.to_vector(), x.grad().to_vector(), w.grad().to_vector(), b.defined() ? b.grad().to_vector() : std::vector<float>{}};
}

#if GATEDRCCB_CONV_AVX512
// The dispatch conditions of the case, and its results bitwise against the intended kernels called directly.
void check_paths(const Case& c, const TD& xd, const TD& wd, const TD& bd, const TD& gyd, const Results& op) {
  const TF x = to_float(xd), w = to_float(wd), b = to_float(bd), gy = to_float(gyd);
  const float* bp = b.defined() ? b.data() : nullptr;
  const k::ConvSpec s = d::conv_spec(x, w, b, c.o.stride, c.o.padding, c.o.dilation, c.o.groups, d::ConvPath::Auto);
  const bool dw = c.fwd == Fwd::DwAvx || c.fwd == Fwd::DwPortable;
  REQUIRE(s.depthwise == dw);
  TF y = TF::empty({s.N, s.Cout, s.g.Ho, s.g.Wo}), gx = TF::empty(x.shape()), gw = TF::empty(w.shape());
  if (dw) {
    REQUIRE(k::dw_avx512_ok(s) == (c.fwd == Fwd::DwAvx));
    REQUIRE(c.bin == (c.fwd == Fwd::DwAvx ? Bin::DwAvx : Bin::DwPortable));
    REQUIRE((c.wg == Wg::Dw3x3) == (c.fwd == Fwd::DwAvx && s.g.kh == 3 && s.g.kw == 3));
    if (c.fwd == Fwd::DwAvx) {
      k::conv_forward_depthwise_avx512(s, x.data(), w.data(), bp, y.data());
      CHECK(op.y == y.to_vector());
      k::conv_backward_input_depthwise_avx512(s, gy.data(), w.data(), gx.data());
      CHECK(op.gx == gx.to_vector());
    }
    if (c.wg == Wg::Dw3x3) {
      k::conv_backward_weight_depthwise_avx512<3, 3>(s, gy.data(), x.data(), gw.data());
      CHECK(op.gw == gw.to_vector());
    }
    return;
  }
  REQUIRE(!k::winograd_forward_ok(s));
  REQUIRE(!k::winograd_weight_ok(s));
  REQUIRE(k::implicit_forward_ok(s) == (c.fwd == Fwd::Implicit));
  if (c.fwd == Fwd::Implicit)
    k::conv_forward_implicit_avx512(s, x.data(), w.data(), bp, y.data());
  else
    k::conv_forward_avx512(s, x.data(), w.data(), bp, y.data());
  CHECK(op.y == y.to_vector());
  // The input gradient's dispatch (use_avx512_backward_input): as a forward with >= 32 input channels per group
  // at stride 1, by output phases where they apply and the padded gY is wide enough, else W_gᵀ · gY and col2im.
  const bool as_forward = !s.pointwise && s.Cg >= 32;
  REQUIRE((as_forward && k::implicit_backward_input_ok(s)) == (c.bin == Bin::AsForward));
  REQUIRE(!k::winograd_backward_input_ok(s));
  if (c.bin == Bin::AsForward) {
    k::conv_backward_input_implicit_avx512(s, gy.data(), w.data(), gx.data());
  } else if (c.bin == Bin::Phased) {
    REQUIRE(as_forward);
    REQUIRE(k::phased_backward_input_ok(s));
    REQUIRE(k::conv_backward_input_phased_avx512(s, gy.data(), w.data(), gx.data()));
  } else {
    // (a phased-eligible case whose padded gY is narrower than a vector falls back to this path)
    if (as_forward && k::phased_backward_input_ok(s)) {
      TF scratch = TF::empty(x.shape());
      REQUIRE(!k::conv_backward_input_phased_avx512(s, gy.data(), w.data(), scratch.data()));
    }
    k::conv_backward_input_avx512(s, gy.data(), w.data(), gx.data());
  }
  CHECK(op.gx == gx.to_vector());
  REQUIRE(c.wg == Wg::Outer);
  k::conv_backward_weight_outer_avx512(s, gy.data(), x.data(), gw.data());
  CHECK(op.gw == gw.to_vector());
}
#endif

void run_cases(const std::vector<Case>& cs, uint64_t seed) {
  const int64_t saved_tile = k::conv_tile_target();
  for (const auto& c : cs) {
    const std::string name = c.name;
    CAPTURE(name);
    k::conv_tile_target() = c.tile;
    const TD xd = float_exact(c.x, seed++), wd = float_exact(c.w, seed++);
    const TD bd = c.bias ? float_exact({c.w[0]}, seed++) : TD();
    const TD gyd = float_exact(out_shape(c.x, c.w, c.o), seed++);
    const ConvRefs ref = conv_refs(xd, wd, bd, gyd, c.o);
    for (const bool simd : {true, false}) {
      CAPTURE(simd);
      k::conv_avx512_enabled() = simd;
      const Results r = run_op(xd, wd, bd, gyd, c.o);
      k::conv_avx512_enabled() = true;
      check_fp32("y", r.y, ref.y);
      check_fp32("gx", r.gx, ref.gx);
      check_fp32("gw", r.gw, ref.gw);
      if (c.bias) check_fp32("gb", r.gb, ref.gb);
#if GATEDRCCB_CONV_AVX512
      if (simd) check_paths(c, xd, wd, bd, gyd, r);
#endif
      if (simd) {  // blocks depend on the sizes only: bitwise the same results on one thread
        const int saved = gatedrccb::get_num_threads();
        gatedrccb::set_num_threads(1);
        const Results r1 = run_op(xd, wd, bd, gyd, c.o);
        gatedrccb::set_num_threads(saved);
        CHECK(r1.y == r.y);
        CHECK(r1.gx == r.gx);
        CHECK(r1.gw == r.gw);
        CHECK(r1.gb == r.gb);
      }
    }
  }
  k::conv_tile_target() = saved_tile;
}

}  // namespace

TEST_CASE("conv2d fast paths: fp32 depthwise kernels, forward and gradients, on asymmetric and ragged shapes") {
  // AVX-512 (stride 1, dilation 1, kw <= 8): output rows in 64-column chunks of 4 vectors, then 16-column ones,
  // the last masked; the image borders as lane masks from (ph, pw); the input gradient the same kernel with the
  // flipped taps and padding k - 1 - p (negative where p > k - 1), accumulating over a channel multiplier; the 3×3
  // weight gradient with its taps in registers, summed over the batch. The other shapes run the portable kernels
  // (fp32 weight gradient through dot_lanes' 16-lane vector body and masked tail: runs of 15, 16 and 19-21).
  const std::vector<Case> cs = {
      {"3x3 pad (1,0), Wo 17, batch 2", {2, 3, 6, 19}, {3, 1, 3, 3}, true, {1, {1, 0}, 1, 3}, Fwd::DwAvx, Bin::DwAvx, Wg::Dw3x3},
      {"3x3 pad (0,1), Wo 65 (a 64-chunk + 1), multiplier 2", {1, 2, 5, 65}, {4, 1, 3, 3}, false, {1, {0, 1}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::Dw3x3},
      {"3x3 pad (2,1), Wo 83 (64 + 16 + 3)", {1, 2, 7, 83}, {2, 1, 3, 3}, true, {1, {2, 1}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::Dw3x3},
      {"3x3 pad (3,0) past the kernel, Wo 14", {1, 2, 4, 16}, {2, 1, 3, 3}, true, {1, {3, 0}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::Dw3x3},
      {"3x3 pad (0,2), one output row, Wo 48", {2, 2, 3, 46}, {2, 1, 3, 3}, false, {1, {0, 2}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::Dw3x3},
      {"3x3 pad (1,0), one output column, multiplier 3", {1, 1, 5, 3}, {3, 1, 3, 3}, true, {1, {1, 0}, 1, 1}, Fwd::DwAvx, Bin::DwAvx, Wg::Dw3x3},
      {"3x5 pad (1,2), Wo 16", {1, 2, 4, 16}, {2, 1, 3, 5}, true, {1, {1, 2}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::DwPortable},
      {"2x5 pad (1,2), Wo 21, multiplier 3", {1, 2, 5, 21}, {6, 1, 2, 5}, true, {1, {1, 2}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::DwPortable},
      {"5x5 pad (2,1), Wo 16, batch 2", {2, 2, 6, 18}, {2, 1, 5, 5}, false, {1, {2, 1}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::DwPortable},
      {"1x8 pad (0,3), the widest AVX-512 kernel", {1, 2, 3, 37}, {2, 1, 1, 8}, true, {1, {0, 3}, 1, 2}, Fwd::DwAvx, Bin::DwAvx, Wg::DwPortable},
      {"1x9 pad (0,4): past the AVX-512 kernels", {1, 2, 3, 40}, {2, 1, 1, 9}, false, {1, {0, 4}, 1, 2}, Fwd::DwPortable, Bin::DwPortable, Wg::DwPortable},
      {"3x3 stride (1,2) pad (1,0)", {1, 2, 6, 35}, {2, 1, 3, 3}, true, {{1, 2}, {1, 0}, 1, 2}, Fwd::DwPortable, Bin::DwPortable, Wg::DwPortable},
      {"3x3 stride (2,1) pad (0,1)", {1, 2, 7, 20}, {2, 1, 3, 3}, false, {{2, 1}, {0, 1}, 1, 2}, Fwd::DwPortable, Bin::DwPortable, Wg::DwPortable},
      {"3x3 dilation (1,2) pad (0,2)", {1, 2, 5, 20}, {2, 1, 3, 3}, true, {1, {0, 2}, {1, 2}, 2}, Fwd::DwPortable, Bin::DwPortable, Wg::DwPortable},
      {"3x3 dilation (2,1) pad (2,1)", {1, 2, 6, 18}, {2, 1, 3, 3}, false, {1, {2, 1}, {2, 1}, 2}, Fwd::DwPortable, Bin::DwPortable, Wg::DwPortable},
  };
  run_cases(cs, 7000);
}

TEST_CASE("conv2d fast paths: fp32 dense kernels on per-axis strides, dilations and paddings") {
  // Forward: the implicit GEMM over the (phase-split) padded copy wherever the padded row, over the column stride,
  // is >= 16 wide (local copy for these small inputs, a batch, groups, C_out/groups off the 8-row panels, rows
  // shorter than one vector wrapping onto the next, K past one chunk of 512·kw); else im2col panels. Input gradient: as a forward at stride 1
  // with >= 32 input channels per group; by output phases for strides (dilation 1), or W_gᵀ · gY + col2im when the
  // padded gY is narrower than a vector; W_gᵀ · gY for < 32 channels (channel chunks of >= 64 GEMM rows, tiles by
  // the knob, > 256 output channels: two K chunks of the packed GEMM). Weight gradient: outer products over the
  // phase copy.
  const std::vector<Case> cs = {
      {"s(1,2) d(2,1) p(2,0), C_out 5, batch 2", {2, 3, 9, 40}, {5, 3, 3, 3}, true, {{1, 2}, {2, 0}, {2, 1}, 1}, Fwd::Implicit, Bin::General, Wg::Outer},
      {"s(2,1) d(1,2) p(0,3), groups 2", {1, 4, 10, 12}, {6, 2, 3, 3}, false, {{2, 1}, {0, 3}, {1, 2}, 2}, Fwd::Implicit, Bin::General, Wg::Outer},
      {"s(1,3) p(1,2) 2x4, width 46", {1, 3, 5, 46}, {4, 3, 2, 4}, true, {{1, 3}, {1, 2}, 1, 1}, Fwd::Implicit, Bin::General, Wg::Outer},
      {"padded width 16, rows of 14 (runs wrap rows)", {1, 3, 5, 14}, {4, 3, 3, 3}, true, {1, {0, 1}, 1, 1}, Fwd::Implicit, Bin::General, Wg::Outer},
      {"1x1 p(0,1), K 520: two K chunks of the implicit kernel", {1, 520, 2, 14}, {4, 520, 1, 1}, true, {1, {0, 1}, 1, 1}, Fwd::Implicit, Bin::General, Wg::Outer},
      {"padded width 15: im2col panels", {1, 3, 6, 13}, {4, 3, 3, 3}, true, {1, {1, 1}, 1, 1}, Fwd::Panels, Bin::General, Wg::Outer},
      {"as forward: d(1,2) p(1,3), flipped padding (1,1), 32 -> 8", {1, 32, 6, 20}, {8, 32, 3, 3}, false, {1, {1, 3}, {1, 2}, 1}, Fwd::Implicit, Bin::AsForward, Wg::Outer},
      {"as forward: 3x5 p(0,2), 32 -> 6", {1, 32, 5, 16}, {6, 32, 3, 5}, true, {1, {0, 2}, 1, 1}, Fwd::Implicit, Bin::AsForward, Wg::Outer},
      {"phased: s(1,2) p(1,0), 32 -> 5", {1, 32, 5, 36}, {5, 32, 3, 3}, true, {{1, 2}, {1, 0}, 1, 1}, Fwd::Implicit, Bin::Phased, Wg::Outer},
      {"phased: s(2,3) p(0,1) 3x4, groups 2", {1, 64, 7, 46}, {4, 32, 3, 4}, false, {{2, 3}, {0, 1}, 1, 2}, Fwd::Implicit, Bin::Phased, Wg::Outer},
      {"strided d(1,2): not phased", {1, 32, 7, 36}, {4, 32, 3, 3}, false, {{2, 1}, {1, 0}, {1, 2}, 1}, Fwd::Implicit, Bin::General, Wg::Outer},
      {"phased but narrow gY: W_g^T gY", {1, 32, 6, 9}, {4, 32, 3, 3}, true, {2, 1, 1, 1}, Fwd::Panels, Bin::General, Wg::Outer},
      {"W_g^T gY: 3 channel chunks, 264 outputs (2 K chunks), tiles", {1, 20, 5, 9}, {264, 20, 3, 3}, false, {{2, 1}, {1, 0}, 1, 1}, Fwd::Panels, Bin::General, Wg::Outer, 600},
      {"pointwise W_g^T gY: chunks of 64 + 6, tiles, batch 2", {2, 70, 3, 21}, {12, 70, 1, 1}, true, {}, Fwd::Implicit, Bin::General, Wg::Outer, 100},
  };
  run_cases(cs, 8000);
}

#if GATEDRCCB_CONV_AVX512
TEST_CASE("conv2d fast paths: the im2col-panel forward against the definition (the dispatch never takes it)") {
  // conv_forward_avx512 writes each 48-column panel of im2col by masked loads (im2col_panel48_avx512) where the
  // column stride is 1, the output rows >= 16 and kw <= 8, else by im2col_tile. The dispatch sends it only the
  // convolutions whose padded rows are narrower than 16, whose output rows are narrower still: so the masked-load
  // panels run only when called directly, as here. Runs that wrap onto the next output row, paddings and dilations
  // per axis, a row stride, kw = 8, groups, a batch, K past one 256-chunk of the packed GEMM.
  struct P {
    const char* name;
    Shape x, w;
    bool bias;
    Opt o;
    bool masked;  // panel_im2col_ok
  };
  const std::vector<P> cs = {
      {"3x3 p(1,0), Wo 37, batch 2", {2, 3, 5, 39}, {5, 3, 3, 3}, true, {1, {1, 0}, 1, 1}, true},
      {"s(2,1) d(1,2) p(0,2), Wo 20", {1, 2, 7, 20}, {4, 2, 3, 3}, false, {{2, 1}, {0, 2}, {1, 2}, 1}, true},
      {"1x8 p(0,3), groups 2, Wo 29", {1, 4, 3, 30}, {4, 2, 1, 8}, true, {1, {0, 3}, 1, 2}, true},
      {"3x3 p(2,1), K 270 (two K chunks), Wo 16", {1, 30, 3, 16}, {9, 30, 3, 3}, true, {1, {2, 1}, 1, 1}, true},
      {"Wo 15: im2col_tile", {1, 3, 4, 17}, {4, 3, 3, 3}, true, {1, {1, 0}, 1, 1}, false},
      {"s(1,2): im2col_tile", {1, 3, 4, 40}, {4, 3, 3, 3}, false, {{1, 2}, {0, 1}, 1, 1}, false},
  };
  uint64_t seed = 9000;
  for (const auto& c : cs) {
    const std::string name = c.name;
    CAPTURE(name);
    const TD xd = float_exact(c.x, seed++), wd = float_exact(c.w, seed++);
    const TD bd = c.bias ? float_exact({c.w[0]}, seed++) : TD();
    const TD gyd = float_exact(out_shape(c.x, c.w, c.o), seed++);
    const ConvRefs ref = conv_refs(xd, wd, bd, gyd, c.o);
    const TF x = to_float(xd), w = to_float(wd), b = to_float(bd);
    const k::ConvSpec s = d::conv_spec(x, w, b, c.o.stride, c.o.padding, c.o.dilation, c.o.groups, d::ConvPath::Auto);
    REQUIRE(k::panel_im2col_ok(s.g) == c.masked);
    TF y = TF::empty({s.N, s.Cout, s.g.Ho, s.g.Wo});
    k::conv_forward_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
    check_fp32("y", y.to_vector(), ref.y);
  }
}
#endif
