// Version counters: per storage (views share one), bumped by in-place writers; a node that saved a tensor throws at
// backward, naming the op, when the tensor was written in place after the forward pass.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/matmul.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TD = gr::Tensor<double>;

namespace {
// An in-place write as the library's writers do it: through data(), then one bump.
void overwrite(TD& t, double v) {
  std::fill_n(t.data(), t.numel(), v);
  t.bump_version();
}
TD leaf(const gr::Shape& s, uint64_t seed) { return gradcheck::uniform(s, seed).requires_grad_(); }
}  // namespace

TEST_CASE("the version counter is per storage: views share it, copies do not") {
  TD a = TD::zeros({2, 3});
  CHECK(a.version() == 0);
  TD v = gr::narrow(a, 1, 1, 2);
  TD c = a.clone();
  a.bump_version();
  CHECK(a.version() == 1);
  CHECK(v.version() == 1);
  CHECK(c.version() == 0);
  v.bump_version();
  CHECK(a.version() == 2);
  a.zero_grad();  // no gradient yet: nothing written
  CHECK(a.version() == 2);
  a.set_grad(TD::ones({2, 3}));
  TD g = a.grad();
  a.zero_grad();  // fills the gradient in place
  CHECK(g.version() == 1);
  CHECK(a.version() == 2);
}

TEST_CASE("backward throws naming the op when a tensor it saved was written in place after the forward pass") {
  struct Op {
    const char* name;
    std::function<TD(const TD&, const TD&)> f;
  };
  const std::vector<Op> ops = {
      {"mul", [](const TD& a, const TD& b) { return a * b; }},
      {"div", [](const TD& a, const TD& b) { return a / b; }},
      {"matmul", [](const TD& a, const TD& b) { return gr::matmul(a, gr::transpose(b, 0, 1)); }},
      {"linear", [](const TD& a, const TD& b) { return gr::linear(a, b); }},
  };
  for (const auto& op : ops) {
    CAPTURE(op.name);
    for (int which = 0; which < 2; ++which) {
      CAPTURE(which);
      TD a = leaf({3, 4}, 1), b = leaf({3, 4}, 2);
      TD loss = gr::sum(op.f(a, b));
      overwrite(which == 0 ? a : b, 0.5);  // e.g. an optimizer step between forward and backward
      const std::string saved_by = std::string("saved by '") + op.name + "'";
      // The saved tensor as the op kept it: matmul keeps bᵀ, a view of b.
      const std::string shape = std::string(op.name) == "matmul" && which == 1 ? "[4,3]" : "[3,4]";
      CHECK_GR_ERROR(loss.backward(), "backward", "modified by an inplace operation", saved_by, shape,
                     "is at version 1; expected version 0");
    }
  }
  // Through a view: the view shares the storage's counter, so writing the base is caught too.
  TD base = leaf({2, 4}, 3), w = leaf({2, 2}, 4);
  TD loss = gr::sum(gr::narrow(base, 1, 0, 2) * w);
  TD bd = base.detach();
  overwrite(bd, 1.0);
  CHECK_GR_ERROR(loss.backward(), "saved by 'mul'");
}

TEST_CASE("without an in-place write, or with one on a tensor nobody saved, backward works") {
  TD a = leaf({3, 4}, 5), b = leaf({3, 4}, 6);
  TD loss = gr::sum(a * b);
  a.bump_version();  // bumped before the forward pass: the node saved the new version
  loss = gr::sum(a * b);
  TD other = TD::zeros({3});
  overwrite(other, 2.0);
  loss.backward();
  CHECK(a.grad().to_vector() == b.detach().to_vector());
  // add saves nothing: writing its inputs after the forward pass changes nothing it needs.
  TD c = leaf({2}, 7), d = leaf({2}, 8);
  TD s = gr::sum(c + d);
  overwrite(c, 0.0);
  s.backward();
  CHECK(c.grad().to_vector() == std::vector<double>{1, 1});
  // A backward that threw can run once the value is restored by recomputing: the engine state was not corrupted.
  TD e = leaf({2}, 9), f = leaf({2}, 10);
  TD l1 = gr::sum(e * f);
  overwrite(e, 1.0);
  CHECK_GR_ERROR(l1.backward(), "saved by 'mul'");
  TD l2 = gr::sum(e * f);
  l2.backward();
  CHECK(e.grad().to_vector() == f.detach().to_vector());
}
