// CREStereo's training augmentations (include/gatedrccb/train/augment.hpp), against hand-computed arrays:
//   - flip_swap of a 1×2×3 pair gives the mirrored, swapped images and disparities, twice is the identity, the
//     gated layout's principal points, poses (T_gl_gr stays +b, the RCCB poses follow) and left-only fields;
//   - fill_rect_mean / occlude_right fill exactly one rectangle with the per-channel mean, nothing else changes,
//     the left image and the old storage are never written;
//   - rescale_sample: sizes round(n·s), values and intrinsics by the effective scale, invalid taps give 0 and a
//     binary mask, depth in inverse depth (f'·b/z' is the rescaled disparity), RCCB stays r× the gated grid;
//   - rotate_shift: angle 0 / shift 0 is the identity, shift ±1 moves rows by one, 90° has OpenCV's sense;
//   - determinism per seed, a fixed number of draws, p = 0 never and p = 1 always, bad arguments name the op.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/core/generator.hpp>
#include <gatedrccb/train/augment.hpp>

namespace gr = gatedrccb;
namespace tr = gatedrccb::train;
using gr::Generator;
using gr::Tensor;
using Sample = gr::data::Sample<float>;

namespace {

Tensor<float> T3(int64_t c, int64_t h, int64_t w, std::vector<float> v) { return Tensor<float>::from_vector({c, h, w}, v); }

Tensor<float> rand3(int64_t c, int64_t h, int64_t w, uint64_t seed) {
  Generator g(seed);
  return Tensor<float>::rand({c, h, w}, g);
}

bool same(const Tensor<float>& a, const Tensor<float>& b) {
  if (a.defined() != b.defined()) return false;
  if (!a.defined()) return true;
  return a.shape() == b.shape() && a.to_vector() == b.to_vector();
}

// Every field of the two samples bitwise equal.
bool same_sample(const Sample& a, const Sample& b, bool verbose = true) {
  bool ok = true;
  gr::data::for_each_field<float>([&](const char* name, Tensor<float> Sample::*m) {
    if (!same(a.*m, b.*m)) {
      if (verbose) MESSAGE("field differs: ", std::string(name));
      ok = false;
    }
  });
  return ok;
}

// A deep copy (no shared storage), to compare against after a call.
Sample deep(const Sample& s) {
  Sample o = s;
  gr::data::for_each_field<float>([&](const char*, Tensor<float> Sample::*m) {
    if ((s.*m).defined()) o.*m = Tensor<float>::from_vector((s.*m).shape(), (s.*m).to_vector());
  });
  return o;
}

void check_close(const std::vector<float>& a, const std::vector<float>& b, double tol) {
  REQUIRE(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) CHECK_MESSAGE(std::abs(double(a[i]) - double(b[i])) <= tol, "index ", i, ": ", a[i], " vs ", b[i]);
}

void throws_naming(const std::function<void()>& f, const std::string& op) {
  bool thrown = false;
  try {
    f();
  } catch (const gr::Error& e) {
    thrown = true;
    CHECK_MESSAGE(std::string(e.what()).find(op + ":") != std::string::npos, "message: ", std::string(e.what()));
  }
  CHECK_MESSAGE(thrown, "expected a gatedrccb::Error naming ", op);
}

// The plain-stereo pair of the hand-computed flip: 1×2×3 images and disparities.
Sample plain_pair() {
  Sample s;
  s.image_left = T3(1, 2, 3, {1, 2, 3, 4, 5, 6});
  s.image_right = T3(1, 2, 3, {7, 8, 9, 10, 11, 12});
  s.disparity_left = T3(1, 2, 3, {1, 2, 0, 3, 4, 5});
  s.disparity_right = T3(1, 2, 3, {6, 0, 7, 8, 9, 1});
  s.disparity_valid = T3(1, 2, 3, {1, 1, 0, 1, 1, 1});
  return s;
}

Tensor<float> K(float fx, float fy, float cx, float cy, float skew = 0) {
  return Tensor<float>::from_vector({3, 3}, {fx, skew, cx, 0, fy, cy, 0, 0, 1});
}
Tensor<float> translation(float x, float y, float z) {
  return Tensor<float>::from_vector({4, 4}, {1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1});
}

// This project's gated layout: 3-slice gated pair 2×3, depth both views, RCCB pair at 2×, calibration, LiDAR.
Sample gated_sample() {
  Sample s;
  s.gated_left = rand3(3, 2, 3, 1);
  s.gated_right = rand3(3, 2, 3, 2);
  s.passive_left = rand3(2, 2, 3, 3);
  s.passive_right = rand3(2, 2, 3, 4);
  s.rccb_left = rand3(3, 4, 6, 5);
  s.rccb_right = rand3(3, 4, 6, 6);
  s.depth_left = T3(1, 2, 3, {10, 20, 0, 30, 40, 50});
  s.depth_right = T3(1, 2, 3, {11, 0, 21, 31, 41, 51});
  s.lidar_sparse = T3(1, 2, 3, {0, 20, 0, 0, 0, 50});
  s.lidar_sparse_valid = T3(1, 2, 3, {0, 1, 0, 0, 0, 1});
  s.semantic = T3(1, 2, 3, {1, 1, 2, 2, 3, 3});
  s.K_gated_left = K(100, 101, 0.7f, 0.4f);
  s.K_gated_right = K(102, 103, 1.2f, 0.6f, 0.5f);
  s.K_rccb_left = K(200, 201, 2.5f, 1.5f);
  s.K_rccb_right = K(202, 203, 3.0f, 1.6f);
  s.T_gl_gr = translation(0.5f, 0.01f, 0.02f);
  s.T_gl_cl = translation(0.1f, 0.2f, 0.3f);
  s.T_gl_cr = translation(0.6f, 0.2f, 0.3f);
  s.night = Tensor<float>::scalar(1.f);
  return s;
}

}  // namespace

// ---- flip_swap ----------------------------------------------------------------------------------------------------

TEST_CASE("mirror_swap of a 1x2x3 plain-stereo pair: the mirrored, swapped arrays") {
  Sample s = plain_pair();
  tr::mirror_swap(s);
  CHECK(s.image_left.to_vector() == std::vector<float>{9, 8, 7, 12, 11, 10});
  CHECK(s.image_right.to_vector() == std::vector<float>{3, 2, 1, 6, 5, 4});
  CHECK(s.disparity_left.to_vector() == std::vector<float>{7, 0, 6, 1, 9, 8});
  CHECK(s.disparity_right.to_vector() == std::vector<float>{0, 2, 1, 5, 4, 3});
  CHECK(s.disparity_valid.to_vector() == std::vector<float>{1, 0, 1, 1, 1, 1});  // new disparity_left > 0
  CHECK(s.image_left.shape() == gr::Shape{1, 2, 3});
}

TEST_CASE("flip_swap: p = 1 flips, twice is the identity, the old storage is untouched") {
  const Sample orig = plain_pair();
  Sample s = orig;  // shares storage with orig
  Generator g(7);
  REQUIRE(tr::flip_swap(s, g, 1.0));
  CHECK(s.image_left.to_vector() == std::vector<float>{9, 8, 7, 12, 11, 10});
  CHECK(same_sample(orig, plain_pair()));  // nothing written into the shared tensors
  REQUIRE(tr::flip_swap(s, g, 1.0));
  CHECK(same_sample(s, orig));
}

TEST_CASE("flip_swap, gated layout: principal points, poses, RCCB pair, left-only fields") {
  const Sample orig = gated_sample();
  Sample s = orig;
  tr::mirror_swap(s);
  CHECK(same(s.gated_left, gr::flip(orig.gated_right, {2})));
  CHECK(same(s.gated_right, gr::flip(orig.gated_left, {2})));
  CHECK(same(s.passive_left, gr::flip(orig.passive_right, {2})));
  CHECK(same(s.rccb_left, gr::flip(orig.rccb_right, {2})));
  CHECK(s.depth_left.to_vector() == std::vector<float>{21, 0, 11, 51, 41, 31});
  CHECK(s.depth_right.to_vector() == std::vector<float>{0, 20, 10, 50, 40, 30});
  // c_x -> W − 1 − c_x of the other camera (W = 3 gated, 6 RCCB), the skew negated, the rest kept.
  check_close(s.K_gated_left.to_vector(), {102, -0.5f, 0.8f, 0, 103, 0.6f, 0, 0, 1}, 1e-6);
  check_close(s.K_gated_right.to_vector(), {100, 0, 1.3f, 0, 101, 0.4f, 0, 0, 1}, 1e-6);
  check_close(s.K_rccb_left.to_vector(), {202, 0, 2.0f, 0, 203, 1.6f, 0, 0, 1}, 1e-6);
  check_close(s.K_rccb_right.to_vector(), {200, 0, 2.5f, 0, 201, 1.5f, 0, 0, 1}, 1e-6);
  // T_gl_gr' = M·T⁻¹·M: the +b baseline stays +b, the off-axis components change sign.
  check_close(s.T_gl_gr.to_vector(), translation(0.5f, -0.01f, -0.02f).to_vector(), 1e-7);
  // gl 0, gr 0.5, cl 0.1, cr 0.6 (x) mirrored: new gl at −0.5, new cl = mirrored cr at −0.6, new cr at −0.1.
  check_close(s.T_gl_cl.to_vector(), translation(-0.1f, 0.19f, 0.28f).to_vector(), 1e-6);
  check_close(s.T_gl_cr.to_vector(), translation(0.4f, 0.19f, 0.28f).to_vector(), 1e-6);
  CHECK(!s.lidar_sparse.defined());
  CHECK(!s.lidar_sparse_valid.defined());
  CHECK(!s.semantic.defined());
  CHECK(same(s.night, orig.night));
  // Twice: the identity for everything but the dropped left-only fields.
  Sample expect = deep(orig);
  tr::drop_left_only_fields(expect);
  tr::mirror_swap(s);
  check_close(s.T_gl_gr.to_vector(), orig.T_gl_gr.to_vector(), 1e-7);
  check_close(s.T_gl_cl.to_vector(), orig.T_gl_cl.to_vector(), 1e-6);
  check_close(s.T_gl_cr.to_vector(), orig.T_gl_cr.to_vector(), 1e-6);
  check_close(s.K_gated_left.to_vector(), orig.K_gated_left.to_vector(), 1e-6);
  s.T_gl_gr = expect.T_gl_gr, s.T_gl_cl = expect.T_gl_cl, s.T_gl_cr = expect.T_gl_cr;
  s.K_gated_left = expect.K_gated_left, s.K_gated_right = expect.K_gated_right;
  s.K_rccb_left = expect.K_rccb_left, s.K_rccb_right = expect.K_rccb_right;
  CHECK(same_sample(s, expect));
}

TEST_CASE("flip_swap with a rotated T_gl_gr: twice is the identity, once inverts the rotation's mirror image") {
  Sample s = gated_sample();
  const float c = std::cos(0.1f), sn = std::sin(0.1f);  // rotation about y by 0.1 rad
  s.T_gl_gr = Tensor<float>::from_vector({4, 4}, {c, 0, sn, 0.5f, 0, 1, 0, 0, -sn, 0, c, 0.03f, 0, 0, 0, 1});
  const std::vector<float> t0 = s.T_gl_gr.to_vector();
  tr::mirror_swap(s);
  // M·Rᵀ·M for R about y: the angle is kept (M flips x); translation M·(−Rᵀt).
  const std::vector<float> t1 = s.T_gl_gr.to_vector();
  const double tx = -(double(c) * 0.5 + double(-sn) * 0.03), tz = -(double(sn) * 0.5 + double(c) * 0.03);
  check_close(t1, {c, 0, sn, float(-tx), 0, 1, 0, 0, -sn, 0, c, float(tz), 0, 0, 0, 1}, 1e-6);
  tr::mirror_swap(s);
  check_close(s.T_gl_gr.to_vector(), t0, 1e-6);
}

TEST_CASE("flip_swap does nothing without the right view of the ground truth, or with p = 0") {
  Sample s = plain_pair();
  s.disparity_right = Tensor<float>();
  const Sample before = deep(s);
  Generator g(3);
  CHECK(!tr::can_flip_swap(s));
  CHECK(!tr::flip_swap(s, g, 1.0));
  CHECK(same_sample(s, before));
  throws_naming([&] { tr::mirror_swap(s); }, "mirror_swap");
  // G2D-like: a gated left view only.
  Sample l;
  l.gated_left = rand3(3, 2, 3, 9);
  l.depth_left = T3(1, 2, 3, {1, 2, 3, 4, 5, 6});
  CHECK(!tr::flip_swap(l, g, 1.0));
  // No ground truth at all.
  Sample n = plain_pair();
  n.disparity_left = n.disparity_right = n.disparity_valid = Tensor<float>();
  CHECK(!tr::can_flip_swap(n));
  // p = 0: never, over many draws; p = 1: always.
  for (uint64_t seed = 0; seed < 32; ++seed) {
    Sample a = plain_pair(), b = plain_pair();
    Generator g0(seed), g1(seed);
    CHECK(!tr::flip_swap(a, g0, 0.0));
    CHECK(same_sample(a, plain_pair()));
    CHECK(tr::flip_swap(b, g1, 1.0));
    CHECK(!same(b.image_left, plain_pair().image_left));
  }
}

TEST_CASE("flip_swap with p = 0.5 flips some seeds and not others") {
  int flips = 0;
  for (uint64_t seed = 0; seed < 64; ++seed) {
    Sample s = plain_pair();
    Generator g(seed);
    flips += tr::flip_swap(s, g, 0.5) ? 1 : 0;
  }
  CHECK(flips > 16);
  CHECK(flips < 48);
}

// ---- occlusion ----------------------------------------------------------------------------------------------------

TEST_CASE("fill_rect_mean: the hand-computed rectangle, the mean taken before the fill") {
  const Tensor<float> img = Tensor<float>::from_vector({2, 3, 4}, {0, 1, 2,  3,  4,  5,  6,  7,  8,  9,  10, 11,
                                                                   0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 12});
  const Tensor<float> out = tr::fill_rect_mean(img, 1, 1, 3, 3);
  CHECK(out.to_vector() == std::vector<float>{0, 1, 2, 3, 4, 5.5f, 5.5f, 7, 8, 5.5f, 5.5f, 11,
                                              0, 0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 12});
  CHECK(img.to_vector()[5] == 5.f);  // a new tensor
  CHECK(same(tr::fill_rect_mean(img, 2, 1, 2, 4), img));  // an empty rectangle
}

TEST_CASE("occlude_right: exactly one rectangle of the per-channel mean, the rest and the left image untouched") {
  int occluded = 0;
  for (uint64_t seed = 0; seed < 24; ++seed) {
    Sample s;
    s.image_left = rand3(3, 12, 16, 100 + seed);
    s.image_right = rand3(3, 12, 16, 200 + seed);
    const Sample before = deep(s);
    const Tensor<float> handle = s.image_right;
    Generator g(seed);
    REQUIRE(tr::occlude_right(tr::crestereo_right_image(s), g, 1.0, 2, 5));
    ++occluded;
    CHECK(same(s.image_left, before.image_left));
    CHECK(same(handle, before.image_right));  // the old storage was not written
    const std::vector<float> a = before.image_right.to_vector(), b = s.image_right.to_vector();
    // The changed pixels of channel 0 span a box; every pixel in it holds the channel's mean, the rest is bitwise equal.
    int64_t y0 = 99, y1 = -1, x0 = 99, x1 = -1;
    for (int64_t y = 0; y < 12; ++y)
      for (int64_t x = 0; x < 16; ++x)
        if (a[size_t(y * 16 + x)] != b[size_t(y * 16 + x)])
          y0 = std::min(y0, y), y1 = std::max(y1, y + 1), x0 = std::min(x0, x), x1 = std::max(x1, x + 1);
    REQUIRE(y1 > y0);
    // Half-sizes in [2, 5): sides 4, 6 or 8, inside the 12x16 image.
    CHECK((y1 - y0) % 2 == 0);
    CHECK((x1 - x0) % 2 == 0);
    CHECK((y1 - y0 >= 4 && y1 - y0 <= 8));
    CHECK((x1 - x0 >= 4 && x1 - x0 <= 8));
    for (int64_t c = 0; c < 3; ++c) {
      double sum = 0;
      for (int64_t i = 0; i < 12 * 16; ++i) sum += double(a[size_t(c * 192 + i)]);
      const float mean = float(sum / 192.0);
      for (int64_t y = 0; y < 12; ++y)
        for (int64_t x = 0; x < 16; ++x) {
          const size_t i = size_t(c * 192 + y * 16 + x);
          if (y >= y0 && y < y1 && x >= x0 && x < x1)
            CHECK(b[i] == mean);
          else
            CHECK(b[i] == a[i]);
        }
    }
  }
  CHECK(occluded == 24);
}

TEST_CASE("occlude_right: a rectangle larger than the image covers that axis; p = 0 never, draws fixed") {
  Tensor<float> img = rand3(1, 4, 40, 5);
  const Tensor<float> orig = img;
  Generator g(11);
  REQUIRE(tr::occlude_right(img, g, 1.0, 5, 6));  // h = 5: 10 rows > 4, 10 of 40 columns
  const std::vector<float> b = img.to_vector();
  int changed_cols = 0;
  for (int64_t x = 0; x < 40; ++x) {
    bool col = b[size_t(x)] != orig.to_vector()[size_t(x)];
    for (int64_t y = 1; y < 4; ++y) CHECK((b[size_t(y * 40 + x)] != orig.to_vector()[size_t(y * 40 + x)]) == col);
    changed_cols += col ? 1 : 0;
  }
  CHECK(changed_cols == 10);
  for (uint64_t seed = 0; seed < 16; ++seed) {
    Tensor<float> t = orig;
    Generator g0(seed);
    CHECK(!tr::occlude_right(t, g0, 0.0));
    CHECK(same(t, orig));
    CHECK(g0.state().offset == 5);
  }
}

TEST_CASE("occlusion_half_range: CREStereo's [50, 100) at 384x512, scaled for small frames") {
  CHECK(tr::occlusion_half_range(384, 512).lo == 50);
  CHECK(tr::occlusion_half_range(384, 512).hi == 100);
  CHECK(tr::occlusion_half_range(64, 128).lo == 8);
  CHECK(tr::occlusion_half_range(64, 128).hi == 17);
  CHECK(tr::occlusion_half_range(768, 512).lo == 50);  // the smaller ratio
  CHECK(tr::occlusion_half_range(1, 1).lo == 1);
  CHECK(tr::occlusion_half_range(1, 1).hi == 2);
}

// ---- rescale ------------------------------------------------------------------------------------------------------

TEST_CASE("rescale_sample by 0.5: 2x2 block means, disparity values x0.5, invalid taps give 0, intrinsics") {
  Sample s;
  s.image_left = T3(1, 2, 4, {0, 2, 4, 6, 2, 4, 6, 8});
  s.image_right = T3(1, 2, 4, {1, 1, 1, 1, 3, 3, 3, 3});
  s.disparity_left = T3(1, 2, 4, {2, 4, 6, 8, 2, 4, 6, 8});
  s.disparity_right = T3(1, 2, 4, {2, 4, 0, 8, 2, 4, 6, 8});
  s.disparity_valid = T3(1, 2, 4, {1, 1, 1, 1, 1, 1, 1, 0});
  s.depth_left = T3(1, 2, 4, {1, 2, 4, 4, 1, 2, 4, 0});
  s.K_gated_left = K(10, 12, 1.5f, 0.5f);
  s.gated_left = rand3(3, 2, 4, 4);
  tr::rescale_sample(s, 0.5);
  CHECK(s.image_left.shape() == gr::Shape{1, 1, 2});
  CHECK(s.image_left.to_vector() == std::vector<float>{2, 6});
  CHECK(s.image_right.to_vector() == std::vector<float>{2, 2});
  CHECK(s.disparity_left.to_vector() == std::vector<float>{1.5f, 3.5f});
  CHECK(s.disparity_right.to_vector() == std::vector<float>{1.5f, 0});
  CHECK(s.disparity_valid.to_vector() == std::vector<float>{1, 0});
  // Depth in inverse depth: 1 / mean(1, 1/2, 1, 1/2) = 4/3; the second block has a 0 -> no value.
  check_close(s.depth_left.to_vector(), {4.f / 3.f, 0}, 1e-6);
  // f·s, c' = (c + 0.5)·s − 0.5: the centre of a 4-wide row (1.5) is the centre of a 2-wide one (0.5).
  check_close(s.K_gated_left.to_vector(), {5, 0, 0.5f, 0, 6, 0, 0, 0, 1}, 1e-6);
}

TEST_CASE("rescale_sample: round(n·s) sizes, values by the effective scale W'/W, s = 1 the identity") {
  Sample s;
  s.image_left = rand3(3, 3, 5, 1);
  s.image_right = rand3(3, 3, 5, 2);
  s.disparity_left = Tensor<float>::full({1, 3, 5}, 10.f);
  Sample id = deep(s);
  tr::rescale_sample(s, 0.5);  // 1.5 -> 2, 2.5 -> 3 (halves away from zero)
  CHECK(s.image_left.shape() == gr::Shape{3, 2, 3});
  CHECK(s.disparity_left.shape() == gr::Shape{1, 2, 3});
  check_close(s.disparity_left.to_vector(), std::vector<float>(6, 6.f), 1e-5);  // 10 · 3/5, not 10 · 0.5
  const Sample before = deep(id);
  tr::rescale_sample(id, 1.0);
  CHECK(same_sample(id, before));
  // Upscaling works too.
  Sample up = deep(before);
  tr::rescale_sample(up, 2.0);
  CHECK(up.image_left.shape() == gr::Shape{3, 6, 10});
  check_close(up.disparity_left.to_vector(), std::vector<float>(60, 20.f), 1e-5);
}

TEST_CASE("rescale_sample: depth-derived disparity f'·b/z' equals the rescaled disparity; RCCB stays 2x") {
  const int64_t H = 6, W = 10;
  const float f = 50, b = 0.2f;
  Sample s;
  s.gated_left = rand3(3, H, W, 1);
  s.gated_right = rand3(3, H, W, 2);
  s.rccb_left = rand3(3, 2 * H, 2 * W, 3);
  s.K_gated_left = K(f, f, 4.5f, 2.5f);
  s.K_rccb_left = K(2 * f, 2 * f, 9.5f, 5.5f);
  std::vector<float> z(size_t(H * W)), d(size_t(H * W));
  Generator g(5);
  for (size_t i = 0; i < z.size(); ++i) {
    z[i] = float(5 + 45 * g.uniform());
    d[i] = f * b / z[i];
  }
  s.depth_left = T3(1, H, W, z);
  s.disparity_left = T3(1, H, W, d);
  tr::rescale_sample(s, 0.75);  // 6 -> 5 (4.5), 10 -> 8 (7.5)
  REQUIRE(s.depth_left.shape() == gr::Shape{1, 5, 8});
  CHECK(s.rccb_left.shape() == gr::Shape{3, 10, 16});  // 2x the new gated grid, not round(9) x round(15)
  const float fx = s.K_gated_left.to_vector()[0];
  CHECK(std::abs(fx - f * 0.8f) < 1e-4f);  // the effective scale 8/10
  CHECK(std::abs(s.K_rccb_left.to_vector()[0] - 2 * f * 0.8f) < 1e-4f);
  const std::vector<float> z2 = s.depth_left.to_vector(), d2 = s.disparity_left.to_vector();
  for (size_t i = 0; i < z2.size(); ++i) {
    REQUIRE(z2[i] > 0);
    CHECK(std::abs(fx * b / z2[i] - d2[i]) <= 1e-5 * d2[i] + 1e-6);
  }
}

TEST_CASE("rescale_sample: LiDAR and semantic by nearest neighbour (values kept), masks binary") {
  Sample s;
  s.gated_left = rand3(3, 4, 4, 1);
  s.lidar_sparse = T3(1, 4, 4, {0, 7, 0, 0, 0, 0, 9, 0, 3, 0, 0, 0, 0, 0, 0, 5});
  s.semantic = T3(1, 4, 4, {1, 1, 2, 2, 1, 1, 2, 2, 3, 3, 4, 4, 3, 3, 4, 4});
  s.disparity_left = rand3(1, 4, 4, 2);
  s.disparity_valid = T3(1, 4, 4, {1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1});
  tr::rescale_sample(s, 0.75);
  CHECK(s.semantic.shape() == gr::Shape{1, 3, 3});
  for (float v : s.lidar_sparse.to_vector()) CHECK((v == 0 || v == 7 || v == 9 || v == 3 || v == 5));
  for (float v : s.semantic.to_vector()) CHECK((v == 1 || v == 2 || v == 3 || v == 4));
  int zeros = 0;
  for (float v : s.disparity_valid.to_vector()) {
    CHECK((v == 0.f || v == 1.f));
    zeros += v == 0.f ? 1 : 0;
  }
  CHECK(zeros >= 1);
}

TEST_CASE("random_rescale: s in [lo, hi), one draw, deterministic") {
  for (uint64_t seed = 0; seed < 8; ++seed) {
    Sample a = plain_pair(), b = plain_pair();
    Generator ga(seed), gb(seed);
    const double sa = tr::random_rescale(a, ga, 0.6, 1.0);
    const double sb = tr::random_rescale(b, gb, 0.6, 1.0);
    CHECK(sa == sb);
    CHECK(same_sample(a, b));
    CHECK(sa >= 0.6);
    CHECK(sa < 1.0);
    CHECK(ga.state().offset == 1);
    CHECK(a.image_left.size(2) == int64_t(std::llround(3 * sa)));
  }
  Sample c = plain_pair();
  Generator g(1);
  CHECK(tr::random_rescale(c, g, 1.0, 1.0) == 1.0);
  CHECK(same_sample(c, plain_pair()));
}

// ---- rectification jitter -----------------------------------------------------------------------------------------

TEST_CASE("rotate_shift: angle 0 / shift 0 is the identity, shift ±1 moves rows by one") {
  const Tensor<float> img = rand3(3, 5, 7, 3);
  check_close(tr::rotate_shift(img, 0, 2.3, 1.7, 0).to_vector(), img.to_vector(), 1e-6);
  const std::vector<float> a = img.to_vector();
  const std::vector<float> down = tr::rotate_shift(img, 0, 0, 0, 1).to_vector();
  const std::vector<float> up = tr::rotate_shift(img, 0, 3, 2, -1).to_vector();
  std::vector<float> want_down(a.size()), want_up(a.size());
  for (int64_t c = 0; c < 3; ++c)
    for (int64_t y = 0; y < 5; ++y)
      for (int64_t x = 0; x < 7; ++x) {
        const size_t i = size_t((c * 5 + y) * 7 + x);
        want_down[i] = y >= 1 ? a[size_t((c * 5 + y - 1) * 7 + x)] : 0.f;
        want_up[i] = y + 1 < 5 ? a[size_t((c * 5 + y + 1) * 7 + x)] : 0.f;
      }
  check_close(down, want_down, 1e-6);
  check_close(up, want_up, 1e-6);
  // Border padding replicates the edge row instead of 0.
  const std::vector<float> border = tr::rotate_shift(img, 0, 0, 0, 1, gr::PaddingMode::Border).to_vector();
  check_close({border[0], border[6]}, {a[0], a[6]}, 1e-6);
}

TEST_CASE("rotate_shift: 90 degrees about the centre of a 3x3 image has cv2.getRotationMatrix2D's sense") {
  // v(x, y) = 3y + x; dst = A(src − c) + c with A = [[cos, sin], [−sin, cos]]: src (2, 1) lands on (1, 0).
  const Tensor<float> img = T3(1, 3, 3, {0, 1, 2, 3, 4, 5, 6, 7, 8});
  const std::vector<float> out = tr::rotate_shift(img, 90, 1, 1, 0).to_vector();
  check_close(out, {2, 5, 8, 1, 4, 7, 0, 3, 6}, 1e-5);
}

TEST_CASE("right_rectification_jitter: p = 0 never, p = 1 always, zero ranges are the identity, 5 draws") {
  const Tensor<float> img = rand3(3, 8, 10, 4);
  for (uint64_t seed = 0; seed < 16; ++seed) {
    Tensor<float> a = img, b = img, c = img;
    Generator g0(seed), g1(seed), g2(seed);
    CHECK(!tr::right_rectification_jitter(a, g0, 0.0));
    CHECK(same(a, img));
    CHECK(tr::right_rectification_jitter(b, g1, 1.0));
    CHECK(!same(b, img));
    CHECK(same(img, rand3(3, 8, 10, 4)));  // the old storage was not written
    CHECK(tr::right_rectification_jitter(c, g2, 1.0, 0.0, 0.0));
    check_close(c.to_vector(), img.to_vector(), 1e-6);
    CHECK(g0.state().offset == 5);
    CHECK(g1.state().offset == 5);
  }
}

// ---- the pipeline -------------------------------------------------------------------------------------------------

namespace {
Sample pipeline(uint64_t seed) {
  Sample s = gated_sample();
  Generator g(seed);
  tr::drop_left_only_fields(s);
  tr::flip_swap(s, g);
  tr::right_rectification_jitter(tr::crestereo_right_image(s), g);
  tr::random_rescale(s, g);
  tr::occlude_right(tr::crestereo_right_image(s), g, 0.5, 1, 2);
  return s;
}
}  // namespace

TEST_CASE("determinism: the same seed gives bitwise equal samples, other seeds differ") {
  const Sample a = pipeline(42), b = pipeline(42);
  CHECK(same_sample(a, b));
  int differ = 0;
  for (uint64_t seed = 0; seed < 6; ++seed) differ += same_sample(pipeline(seed), a, false) ? 0 : 1;
  CHECK(differ >= 5);
  // A fixed number of draws whatever happens: 1 + 5 + 1 + 5.
  Sample s = gated_sample();
  tr::drop_left_only_fields(s);
  Generator g(9);
  tr::flip_swap(s, g);
  tr::right_rectification_jitter(tr::crestereo_right_image(s), g);
  tr::random_rescale(s, g);
  tr::occlude_right(tr::crestereo_right_image(s), g);
  CHECK(g.state().offset == 12);
}

TEST_CASE("crestereo_right_image: image_right for plain stereo data, gated_right otherwise") {
  Sample p = plain_pair();
  CHECK(&tr::crestereo_right_image(p) == &p.image_right);
  Sample q = gated_sample();
  CHECK(&tr::crestereo_right_image(q) == &q.gated_right);
}

// ---- bad arguments ------------------------------------------------------------------------------------------------

TEST_CASE("bad arguments throw gatedrccb::Error naming the op") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Generator g(0);
  Tensor<float> flat = Tensor<float>::zeros({4, 5});  // 2-D
  Tensor<float> img = rand3(3, 4, 5, 1);
  Tensor<float> undef;
  throws_naming([&] { tr::occlude_right(flat, g); }, "occlude_right");
  throws_naming([&] { tr::occlude_right(undef, g); }, "occlude_right");
  throws_naming([&] { tr::occlude_right(img, g, 1.5); }, "occlude_right");
  throws_naming([&] { tr::occlude_right(img, g, -0.1); }, "occlude_right");
  throws_naming([&] { tr::occlude_right(img, g, nan); }, "occlude_right");
  throws_naming([&] { tr::occlude_right(img, g, 0.5, 10, 10); }, "occlude_right");
  throws_naming([&] { tr::occlude_right(img, g, 0.5, 0, 10); }, "occlude_right");
  throws_naming([&] { tr::right_rectification_jitter(flat, g); }, "right_rectification_jitter");
  throws_naming([&] { tr::right_rectification_jitter(img, g, 2.0); }, "right_rectification_jitter");
  throws_naming([&] { tr::right_rectification_jitter(img, g, 0.5, -1.0); }, "right_rectification_jitter");
  throws_naming([&] { tr::right_rectification_jitter(img, g, 0.5, 0.1, nan); }, "right_rectification_jitter");
  throws_naming([&] { tr::rotate_shift(flat, 0, 0, 0, 0); }, "rotate_shift");
  throws_naming([&] { tr::rotate_shift(img, nan, 0, 0, 0); }, "rotate_shift");
  throws_naming([&] { tr::fill_rect_mean(img, 0, 0, 5, 5); }, "fill_rect_mean");
  throws_naming([&] { tr::fill_rect_mean(img, 2, 0, 1, 5); }, "fill_rect_mean");
  throws_naming([&] { tr::occlusion_half_range(0, 5); }, "occlusion_half_range");
  {
    Sample s = plain_pair();
    throws_naming([&] { tr::random_rescale(s, g, 1.0, 0.6); }, "random_rescale");
    throws_naming([&] { tr::random_rescale(s, g, 0.0, 0.6); }, "random_rescale");
    throws_naming([&] { tr::random_rescale(s, g, nan, 0.6); }, "random_rescale");
    throws_naming([&] { tr::rescale_sample(s, 0.0); }, "rescale_sample");
    throws_naming([&] { tr::rescale_sample(s, -1.0); }, "rescale_sample");
    throws_naming([&] { tr::flip_swap(s, g, 1.01); }, "flip_swap");
    throws_naming([&] { tr::flip_swap(s, g, nan); }, "flip_swap");
  }
  {
    Sample s = plain_pair();
    s.image_left = Tensor<float>::zeros({2, 3});  // a 2-D image
    throws_naming([&] { tr::flip_swap(s, g); }, "flip_swap");
    throws_naming([&] { tr::rescale_sample(s, 0.5); }, "rescale_sample");
  }
  {
    Sample s = plain_pair();
    s.image_right = rand3(1, 2, 4, 1);  // the views differ in shape
    throws_naming([&] { tr::flip_swap(s, g); }, "flip_swap");
    throws_naming([&] { tr::mirror_swap(s); }, "mirror_swap");
  }
  {
    Sample s = gated_sample();
    s.K_gated_left = Tensor<float>::zeros({2, 2});
    throws_naming([&] { tr::flip_swap(s, g); }, "flip_swap");
    throws_naming([&] { tr::rescale_sample(s, 0.5); }, "rescale_sample");
    Sample t = gated_sample();
    t.T_gl_gr = Tensor<float>::zeros({3, 4});
    throws_naming([&] { tr::flip_swap(t, g); }, "flip_swap");
  }
  {
    Sample s;
    s.K_gated_left = K(1, 1, 0, 0);
    s.image_left = rand3(3, 2, 2, 1);
    throws_naming([&] { tr::rescale_sample(s, 0.5); }, "rescale_sample");
  }
}
