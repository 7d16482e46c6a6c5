// flip (torch.flip): hand-computed forward cases, non-contiguous inputs, gradients in double, errors.
#include <doctest/doctest.h>

#include <algorithm>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/flip.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
using TD = Tensor<double>;
using TF = Tensor<float>;

TEST_CASE("flip: 1-D, 4-D along W, several dims, empty dims") {
  TF a = TF::from_vector({5}, {1, 2, 3, 4, 5});
  CHECK(gr::flip(a, {0}).to_vector() == std::vector<float>{5, 4, 3, 2, 1});
  CHECK(gr::flip(a, {-1}).to_vector() == std::vector<float>{5, 4, 3, 2, 1});

  // 1×2×2×3 (N, C, H, W) = 0..11; along W each row of 3 reverses.
  TF x = gradcheck::iota<float>({1, 2, 2, 3});
  TF w = gr::flip(x, {3});
  CHECK(w.shape() == Shape{1, 2, 2, 3});
  CHECK(w.is_contiguous());
  CHECK_FALSE(w.shares_storage(x));
  CHECK(w.to_vector() == std::vector<float>{2, 1, 0, 5, 4, 3, 8, 7, 6, 11, 10, 9});
  // Along H: rows swap inside each channel.
  CHECK(gr::flip(x, {-2}).to_vector() == std::vector<float>{3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8});
  // Along C and W: channel order reversed, each row reversed.
  CHECK(gr::flip(x, {1, -1}).to_vector() == std::vector<float>{8, 7, 6, 11, 10, 9, 2, 1, 0, 5, 4, 3});
  // Along every dim: the whole sequence reversed (the dims' order in the list does not matter).
  std::vector<float> rev = x.to_vector();
  std::reverse(rev.begin(), rev.end());
  CHECK(gr::flip(x, {0, 1, 2, 3}).to_vector() == rev);
  CHECK(gr::flip(x, {3, -3, 2}).to_vector() == rev);
  // Flipping twice is the identity.
  CHECK(gr::flip(gr::flip(x, {1, 3}), {3, 1}).to_vector() == x.to_vector());

  // Empty dims: an unchanged copy (PyTorch also copies).
  TF e = gr::flip(x, {});
  CHECK(e.to_vector() == x.to_vector());
  CHECK_FALSE(e.shares_storage(x));

  // 0-dim, size-1 and empty tensors.
  CHECK(gr::flip(TF::scalar(7), {0}).item() == 7.0f);
  CHECK(gr::flip(TF::scalar(7), {}).dim() == 0);
  CHECK(gr::flip(TF::from_vector({1, 3}, {1, 2, 3}), {0}).to_vector() == std::vector<float>{1, 2, 3});
  CHECK(gr::flip(TF::zeros({2, 0, 3}), {1, 2}).shape() == Shape{2, 0, 3});
}

TEST_CASE("flip reads non-contiguous views in their own order") {
  // t = transpose of a 2×3 (values 0..5) is 3×2 [[0,3],[1,4],[2,5]]; flipped along dim 1: [[3,0],[4,1],[5,2]].
  TF base = gradcheck::iota<float>({2, 3});
  TF t = gr::transpose(base, 0, 1);
  REQUIRE_FALSE(t.is_contiguous());
  CHECK(gr::flip(t, {1}).to_vector() == std::vector<float>{3, 0, 4, 1, 5, 2});
  CHECK(gr::flip(t, {0}).to_vector() == std::vector<float>{2, 5, 1, 4, 0, 3});
  CHECK(gr::flip(t, {0, 1}).to_vector() == std::vector<float>{5, 2, 4, 1, 3, 0});
  // A narrowed view with an offset (columns 1..2 of a 2×4: [[1,2],[5,6]]).
  TF n = gr::narrow(gradcheck::iota<float>({2, 4}), 1, 1, 2);
  CHECK(gr::flip(n, {-1}).to_vector() == std::vector<float>{2, 1, 6, 5});
  // A broadcast (stride 0) view.
  TF ex = gr::expand(TF::from_vector({1, 3}, {1, 2, 3}), {2, 3});
  CHECK(gr::flip(ex, {0, 1}).to_vector() == std::vector<float>{3, 2, 1, 3, 2, 1});
  // A permuted 4-D map flipped along its last dim equals flipping the contiguous copy.
  TF p = gr::permute(gradcheck::iota<float>({2, 3, 4, 5}), {0, 3, 1, 2});
  CHECK(gr::flip(p, {-1, 1}).to_vector() == gr::flip(p.contiguous(), {-1, 1}).to_vector());
}

TEST_CASE("flip of a full image matches the index formula and is the same for every thread count") {
  // 1×3×540×960 along W: out[c][y][x] = in[c][y][959 - x]. Big enough for parallel_for to split the rows.
  TF img = gradcheck::iota<float>({1, 3, 540, 960});
  TF f = gr::flip(img, {3});
  const float* o = f.data();
  const float* in = img.data();
  int64_t bad = 0;
  for (int64_t r = 0; r < 3 * 540; ++r)
    for (int64_t x = 0; x < 960; ++x) bad += o[r * 960 + x] != in[r * 960 + 959 - x];
  CHECK(bad == 0);
  const int threads = gr::get_num_threads();
  gr::set_num_threads(1);
  TF one = gr::flip(img, {2, 3});
  gr::set_num_threads(threads);
  CHECK(one.to_vector() == gr::flip(img, {2, 3}).to_vector());
}

TEST_CASE("gradients of flip (double, every element)") {
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD x = uniform({2, 3, 4}, 11), m = uniform({1, 2, 3, 5}, 12);
  gradcheck::check_all({
      {"flip dim 0", [](const V& v) { return gr::flip(v[0], {0}); }, {x}},
      {"flip last", [](const V& v) { return gr::flip(v[0], {-1}); }, {x}},
      {"flip two dims", [](const V& v) { return gr::flip(v[0], {2, 0}); }, {x}},
      {"flip all dims of a map", [](const V& v) { return gr::flip(v[0], {0, 1, 2, 3}); }, {m}},
      {"flip W of a map", [](const V& v) { return gr::flip(v[0], {3}); }, {m}},
      {"flip empty dims", [](const V& v) { return gr::flip(v[0], {}); }, {x}},
      {"flip of a transpose", [](const V& v) { return gr::flip(gr::transpose(v[0], 0, 2), {1}); }, {x}},
      {"flip, then product with the input", [](const V& v) { return gr::flip(v[0], {1}) * v[0]; }, {x}},
  });
}

TEST_CASE("flip errors name the op and the shape") {
  TF x = gradcheck::iota<float>({2, 3, 4});
  CHECK_GR_ERROR(gr::flip(x, {3}), "flip:", "dim 3", "[2,3,4]");
  CHECK_GR_ERROR(gr::flip(x, {-4}), "flip:", "dim -4", "[2,3,4]");
  CHECK_GR_ERROR(gr::flip(x, {1, 1}), "flip:", "more than once", "[2,3,4]");
  CHECK_GR_ERROR(gr::flip(x, {2, -1}), "flip:", "more than once", "[2,-1]", "[2,3,4]");
  CHECK_GR_ERROR(gr::flip(TF(), {0}), "flip:", "undefined");
}
