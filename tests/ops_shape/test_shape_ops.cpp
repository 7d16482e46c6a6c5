// Shape ops: forward values on hand-computed cases, views sharing storage, gradients in double, errors.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
using TD = Tensor<double>;
using TF = Tensor<float>;


TEST_CASE("reshape: views of contiguous data, -1 inferred, copies of non-contiguous data") {
  TF x = gradcheck::iota<float>({2, 3, 4});
  TF r = gr::reshape(x, {4, -1});
  CHECK(r.shape() == Shape{4, 6});
  CHECK(r.shares_storage(x));
  CHECK(r.to_vector() == x.to_vector());
  CHECK(gr::reshape(x, {24}).shape() == Shape{24});
  CHECK(gr::reshape(gr::reshape(x, {24}), {2, 3, 4}).to_vector() == x.to_vector());
  // Writing through the view is seen by the base (a real view).
  r.data()[5] = 100.0f;
  CHECK(x.data()[5] == 100.0f);
  // A transposed 2x3 -> 3x2 -> reshape to 6 reads in the view's row-major order.
  TF t = gr::transpose(TF::from_vector({2, 3}, {1, 2, 3, 4, 5, 6}), 0, 1);
  TF rt = gr::reshape(t, {6});
  CHECK_FALSE(rt.shares_storage(t));
  CHECK(rt.to_vector() == std::vector<float>{1, 4, 2, 5, 3, 6});
  // 0-dim <-> 1 element.
  TF s = TF::scalar(3);
  CHECK(gr::reshape(s, {1, 1}).shape() == Shape{1, 1});
  CHECK(gr::reshape(gr::reshape(s, {1}), {}).dim() == 0);
  // Empty tensors.
  CHECK(gr::reshape(TF::zeros({0, 3}), {3, 0}).shape() == Shape{3, 0});
}

TEST_CASE("reshape and flatten errors name the op and the shapes") {
  TF x = gradcheck::iota<float>({2, 3, 4});
  CHECK_GR_ERROR(gr::reshape(x, {5, 5}), "reshape:", "[5,5]", "[2,3,4]");
  CHECK_GR_ERROR(gr::reshape(x, {-1, -1}), "reshape:", "only one dim may be -1", "[2,3,4]");
  CHECK_GR_ERROR(gr::reshape(x, {5, -1}), "reshape:", "[5,-1]", "[2,3,4]");
  CHECK_GR_ERROR(gr::reshape(x, {-2, 12}), "reshape:", "invalid size -2");
  CHECK_GR_ERROR(gr::reshape(TF::zeros({0, 3}), {0, -1}), "reshape:", "[0,-1]");
  CHECK_GR_ERROR(gr::flatten(x, 2, 1), "flatten:", "start_dim 2", "[2,3,4]");
  CHECK_GR_ERROR(gr::flatten(x, 0, 3), "flatten:", "dim 3", "[2,3,4]");
}

TEST_CASE("flatten merges a dim range") {
  TF x = gradcheck::iota<float>({2, 3, 4, 5});
  CHECK(gr::flatten(x).shape() == Shape{120});
  CHECK(gr::flatten(x, 1).shape() == Shape{2, 60});
  CHECK(gr::flatten(x, 1, 2).shape() == Shape{2, 12, 5});
  CHECK(gr::flatten(x, -2, -1).shape() == Shape{2, 3, 20});
  CHECK(gr::flatten(x, 2, 2).shape() == Shape{2, 3, 4, 5});
  CHECK(gr::flatten(x, 1).shares_storage(x));
  CHECK(gr::flatten(TF::scalar(2)).shape() == Shape{1});
}

TEST_CASE("permute and transpose are views with permuted strides") {
  TF x = gradcheck::iota<float>({2, 3, 4});
  TF p = gr::permute(x, {2, 0, 1});
  CHECK(p.shape() == Shape{4, 2, 3});
  CHECK(p.strides() == Shape{1, 12, 4});
  CHECK(p.shares_storage(x));
  CHECK_FALSE(p.is_contiguous());
  // p[k][i][j] = x[i][j][k] = 12 i + 4 j + k; row-major p: k outer.
  auto v = p.to_vector();
  CHECK(v[0] == 0);
  CHECK(v[1] == 4);   // (k=0,i=0,j=1)
  CHECK(v[3] == 12);  // (k=0,i=1,j=0)
  CHECK(v[6] == 1);   // (k=1,i=0,j=0)
  CHECK(gr::permute(x, {-1, 0, 1}).shape() == Shape{4, 2, 3});
  TF t = gr::transpose(x, 0, -1);
  CHECK(t.shape() == Shape{4, 3, 2});
  CHECK(t.to_vector()[1] == 12);
  CHECK(gr::transpose(gr::transpose(x, 1, 2), 1, 2).to_vector() == x.to_vector());
  CHECK_GR_ERROR(gr::permute(x, {0, 1}), "permute:", "[2,3,4]");
  CHECK_GR_ERROR(gr::permute(x, {0, 1, 1}), "permute:", "repeats", "[0,1,1]");
  CHECK_GR_ERROR(gr::permute(x, {0, 1, 3}), "permute:", "dim 3", "[2,3,4]");
  CHECK_GR_ERROR(gr::transpose(x, 0, 3), "transpose:", "dim 3", "[2,3,4]");
}

TEST_CASE("narrow is a view with an offset; bounds checked") {
  TF x = gradcheck::iota<float>({3, 4});
  TF n = gr::narrow(x, 1, 1, 2);
  CHECK(n.shape() == Shape{3, 2});
  CHECK(n.shares_storage(x));
  CHECK(n.to_vector() == std::vector<float>{1, 2, 5, 6, 9, 10});
  CHECK(gr::narrow(x, 0, -1, 1).to_vector() == std::vector<float>{8, 9, 10, 11});
  CHECK(gr::narrow(x, -1, 4, 0).shape() == Shape{3, 0});
  // narrow of a narrow of a transpose
  TF nn = gr::narrow(gr::narrow(gr::transpose(x, 0, 1), 0, 1, 3), 1, 1, 2);
  CHECK(nn.to_vector() == std::vector<float>{5, 9, 6, 10, 7, 11});
  CHECK_GR_ERROR(gr::narrow(x, 1, 3, 2), "narrow:", "[3,4]", "length 2");
  CHECK_GR_ERROR(gr::narrow(x, 1, -5, 1), "narrow:", "start -5", "[3,4]");
  CHECK_GR_ERROR(gr::narrow(x, 2, 0, 1), "narrow:", "dim 2", "[3,4]");
  CHECK_GR_ERROR(gr::narrow(x, 0, 0, -1), "narrow:", "length -1");
}

TEST_CASE("expand: stride-0 views; incompatible shapes throw") {
  TF x = TF::from_vector({3, 1}, {1, 2, 3});
  TF e = gr::expand(x, {2, 3, 4});
  CHECK(e.shape() == Shape{2, 3, 4});
  CHECK(e.strides()[0] == 0);
  CHECK(e.strides()[2] == 0);
  CHECK(e.shares_storage(x));
  auto v = e.to_vector();
  CHECK(v[0] == 1);
  CHECK(v[3] == 1);
  CHECK(v[4] == 2);
  CHECK(v[12] == 1);
  CHECK(gr::expand(x, {-1, 5}).shape() == Shape{3, 5});
  CHECK(gr::expand(x, {3, 0}).shape() == Shape{3, 0});
  CHECK_GR_ERROR(gr::expand(x, {4, 4}), "expand:", "[3,1]", "[4,4]");
  CHECK_GR_ERROR(gr::expand(x, {4}), "expand:", "fewer dims", "[3,1]");
  CHECK_GR_ERROR(gr::expand(x, {-1, 3, 4}), "expand:", "leading", "[3,1]");
}

TEST_CASE("unsqueeze and squeeze") {
  TF x = gradcheck::iota<float>({2, 3});
  CHECK(gr::unsqueeze(x, 0).shape() == Shape{1, 2, 3});
  CHECK(gr::unsqueeze(x, 2).shape() == Shape{2, 3, 1});
  CHECK(gr::unsqueeze(x, -1).shape() == Shape{2, 3, 1});
  CHECK(gr::unsqueeze(x, -3).shape() == Shape{1, 2, 3});
  CHECK(gr::unsqueeze(x, 1).shares_storage(x));
  CHECK(gr::unsqueeze(x, 1).is_contiguous());
  CHECK(gr::unsqueeze(TF::scalar(1), 0).shape() == Shape{1});
  TF y = gr::unsqueeze(gr::unsqueeze(x, 1), 3);  // 2x1x3x1
  CHECK(gr::squeeze(y, 1).shape() == Shape{2, 3, 1});
  CHECK(gr::squeeze(y, -1).shape() == Shape{2, 1, 3});
  CHECK(gr::squeeze(y, 0).shape() == Shape{2, 1, 3, 1});  // size 2: unchanged, as PyTorch
  CHECK(gr::squeeze(y).shape() == Shape{2, 3});
  CHECK(gr::squeeze(y).to_vector() == x.to_vector());
  // unsqueeze of a transposed view keeps reading the right elements.
  TF t = gr::unsqueeze(gr::transpose(x, 0, 1), 1);
  CHECK(t.shape() == Shape{3, 1, 2});
  CHECK(t.to_vector() == std::vector<float>{0, 3, 1, 4, 2, 5});
  CHECK_GR_ERROR(gr::unsqueeze(x, 3), "unsqueeze:", "dim 3", "[2,3]");
  CHECK_GR_ERROR(gr::squeeze(x, 2), "squeeze:", "dim 2", "[2,3]");
}

TEST_CASE("cat and stack: values, braced lists, errors") {
  TF a = TF::from_vector({2, 2}, {1, 2, 3, 4});
  TF b = TF::from_vector({2, 1}, {5, 6});
  CHECK(gr::cat({a, b}, 1).to_vector() == std::vector<float>{1, 2, 5, 3, 4, 6});
  CHECK(gr::cat({a, a}, 0).to_vector() == std::vector<float>{1, 2, 3, 4, 1, 2, 3, 4});
  CHECK(gr::cat({a, gr::transpose(a, 0, 1)}, -1).to_vector() == std::vector<float>{1, 2, 1, 3, 3, 4, 2, 4});
  std::vector<TF> list{a, TF::zeros({2, 0}), b};
  CHECK(gr::cat(list, 1).shape() == Shape{2, 3});
  CHECK_FALSE(gr::cat({a}, 0).shares_storage(a));
  TF s = gr::stack({a, a * 2.0f}, 1);
  CHECK(s.shape() == Shape{2, 2, 2});
  CHECK(s.to_vector() == std::vector<float>{1, 2, 2, 4, 3, 4, 6, 8});
  CHECK(gr::stack({a, a}, -1).shape() == Shape{2, 2, 2});
  CHECK(gr::stack({a, a}, 2).to_vector() == std::vector<float>{1, 1, 2, 2, 3, 3, 4, 4});
  CHECK(gr::stack({TF::scalar(1), TF::scalar(2)}).to_vector() == std::vector<float>{1, 2});
  CHECK_GR_ERROR(gr::cat({a, b}, 0), "cat:", "[2,1]", "[2,2]", "dim 0");
  CHECK_GR_ERROR(gr::cat({a, TF::zeros({2, 2, 1})}, 0), "cat:", "[2,2,1]");
  CHECK_GR_ERROR(gr::cat(std::vector<TF>{}, 0), "cat:", "empty");
  CHECK_GR_ERROR(gr::cat({a, a}, 2), "cat:", "dim 2", "[2,2]");
  CHECK_GR_ERROR(gr::cat({TF::scalar(1), TF::scalar(2)}, 0), "cat:", "0-dim");
  CHECK_GR_ERROR(gr::cat({a, TF()}, 0), "cat:", "tensor 1 is undefined");
  CHECK_GR_ERROR(gr::stack({a, b}, 0), "stack:", "[2,1]", "[2,2]");
  CHECK_GR_ERROR(gr::stack({a, a}, 3), "stack:", "dim 3");
}

TEST_CASE("split and chunk return views of the pieces") {
  TF x = gradcheck::iota<float>({5, 2});
  auto p = gr::split(x, 2, 0);
  REQUIRE(p.size() == 3);
  CHECK(p[0].to_vector() == std::vector<float>{0, 1, 2, 3});
  CHECK(p[2].to_vector() == std::vector<float>{8, 9});
  CHECK(p[1].shares_storage(x));
  auto q = gr::split(x, std::vector<int64_t>{1, 4}, 0);
  REQUIRE(q.size() == 2);
  CHECK(q[1].shape() == Shape{4, 2});
  auto c = gr::chunk(x, 2, -1);
  REQUIRE(c.size() == 2);
  CHECK(c[1].to_vector() == std::vector<float>{1, 3, 5, 7, 9});
  CHECK(gr::chunk(x, 3, 0).size() == 3);  // sizes 2,2,1
  CHECK(gr::chunk(x, 4, 0).size() == 3);  // ceil(5/4)=2 -> 2,2,1: fewer than asked, as PyTorch
  CHECK(gr::chunk(x, 10, 0).size() == 5);
  CHECK(gr::split(x, 7, 0).size() == 1);
  CHECK_GR_ERROR(gr::split(x, 0, 0), "split:", "split_size", "[5,2]");
  CHECK_GR_ERROR(gr::split(x, std::vector<int64_t>{1, 2}, 0), "split:", "[5,2]", "add up to 3");
  CHECK_GR_ERROR(gr::chunk(x, 0, 0), "chunk:", "[5,2]");
  CHECK_GR_ERROR(gr::split(x, 2, 2), "split:", "dim 2", "[5,2]");
}

TEST_CASE("gradients of the shape ops (double, every element)") {
  using gradcheck::Case;
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD x = uniform({2, 3, 4}, 1), y = uniform({2, 2, 4}, 2), z = uniform({2, 3, 1}, 3);
  gradcheck::check_all({
      {"reshape", [](const V& v) { return gr::reshape(v[0], {4, -1}); }, {x}},
      {"reshape of non-contiguous", [](const V& v) { return gr::reshape(gr::transpose(v[0], 0, 2), {-1, 6}); }, {x}},
      {"reshape twice (shared grad)",
       [](const V& v) { return gr::reshape(v[0], {24}) * gr::reshape(gr::permute(v[0], {1, 0, 2}), {24}); }, {x}},
      {"flatten", [](const V& v) { return gr::flatten(v[0], 1); }, {x}},
      {"flatten non-contiguous", [](const V& v) { return gr::flatten(gr::transpose(v[0], 1, 2), 0, -2); }, {x}},
      {"permute", [](const V& v) { return gr::permute(v[0], {2, 0, 1}); }, {x}},
      {"permute then add", [](const V& v) { return gr::permute(v[0], {-1, 1, 0}) + 1.0; }, {x}},
      {"transpose", [](const V& v) { return gr::transpose(v[0], -1, 0); }, {x}},
      {"narrow", [](const V& v) { return gr::narrow(v[0], 1, 1, 2); }, {x}},
      {"narrow negative start", [](const V& v) { return gr::narrow(v[0], -1, -3, 2); }, {x}},
      {"narrow of transpose", [](const V& v) { return gr::narrow(gr::transpose(v[0], 0, 1), 0, 0, 2); }, {x}},
      {"expand", [](const V& v) { return gr::expand(v[0], {2, 2, 3, 5}); }, {z}},
      {"expand -1", [](const V& v) { return gr::expand(v[0], {-1, -1, 3}); }, {z}},
      {"expand of transpose", [](const V& v) { return gr::expand(gr::transpose(v[0], 0, 2), {4, 3, 2}); }, {z}},
      {"unsqueeze", [](const V& v) { return gr::unsqueeze(v[0], -2); }, {x}},
      {"unsqueeze non-contiguous", [](const V& v) { return gr::unsqueeze(gr::transpose(v[0], 0, 1), 0); }, {x}},
      {"squeeze", [](const V& v) { return gr::squeeze(v[0], -1); }, {z}},
      {"squeeze all", [](const V& v) { return gr::squeeze(gr::transpose(v[0], 0, 2)); }, {z}},
      {"cat dim 1", [](const V& v) { return gr::cat({v[0], v[1]}, 1); }, {x, y}},
      {"cat dim -1 non-contiguous",
       [](const V& v) { return gr::cat({gr::transpose(v[0], 1, 2), gr::transpose(v[1], 1, 2)}, -1); }, {x, y}},
      {"cat same tensor twice", [](const V& v) { return gr::cat({v[0], v[0]}, 0); }, {x}},
      {"cat, one input constant", [](const V& v) { return gr::cat({v[0], v[1]}, 1); }, {x, y}, {true, false}},
      {"stack", [](const V& v) { return gr::stack({v[0], v[0] * v[0]}, 1); }, {x}},
      {"stack last", [](const V& v) { return gr::stack({v[0], v[1]}, -1); }, {y, uniform({2, 2, 4}, 4)}},
      {"split",
       [](const V& v) {
         auto p = gr::split(v[0], 2, 1);
         return gr::cat({p[1] * 2.0, p[0] * p[0]}, 1);
       },
       {x}},
      {"split sizes",
       [](const V& v) {
         auto p = gr::split(v[0], std::vector<int64_t>{3, 1}, -1);
         return p[0] * p[1];
       },
       {x}},
      {"chunk",
       [](const V& v) {
         auto p = gr::chunk(v[0], 2, -1);
         return p[0] - p[1] * 3.0;
       },
       {x}},
  });
}
