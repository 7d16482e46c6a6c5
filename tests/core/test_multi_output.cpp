// Multi-output autograd (autograd::record_multi): one node for all outputs, run once with one gradient per output
// (undefined where none arrived), gradient-checked in double for every way a loss can use the outputs; split/chunk
// as the library's multi-output op.
#include <doctest/doctest.h>

#include <memory>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using gr::Tensor;
using TD = Tensor<double>;

namespace {

// What the backward of the last two_out call saw.
struct Calls {
  int runs = 0;
  bool got_u = false, got_v = false;
};

// Two outputs of (a, b), same shape: u = a·b, v = a² + b, recorded as ONE node.
std::vector<TD> two_out(const TD& a, const TD& b, std::shared_ptr<Calls> calls = nullptr) {
  const TD ac = a.detached_contiguous(), bc = b.detached_contiguous();
  TD u = TD::empty(a.shape()), v = TD::empty(a.shape());
  for (int64_t i = 0; i < a.numel(); ++i) {
    u.data()[i] = ac.data()[i] * bc.data()[i];
    v.data()[i] = ac.data()[i] * ac.data()[i] + bc.data()[i];
  }
  gr::autograd::record_multi<double>(
      {u, v}, "two_out", {a, b}, [ac, bc, calls](const std::vector<TD>& g, const std::vector<bool>& need) {
        REQUIRE(g.size() == 2);
        if (calls) {
          ++calls->runs;
          calls->got_u = g[0].defined();
          calls->got_v = g[1].defined();
        }
        TD ga, gb;
        const int64_t n = ac.numel();
        if (need[0]) ga = TD::zeros(ac.shape());
        if (need[1]) gb = TD::zeros(ac.shape());
        for (int64_t i = 0; i < n; ++i) {
          const double x = ac.data()[i], y = bc.data()[i];
          if (g[0].defined()) {  // an output without gradient contributes nothing
            const double gu = g[0].data()[i];
            if (need[0]) ga.data()[i] += gu * y;
            if (need[1]) gb.data()[i] += gu * x;
          }
          if (g[1].defined()) {
            const double gv = g[1].data()[i];
            if (need[0]) ga.data()[i] += gv * 2 * x;
            if (need[1]) gb.data()[i] += gv;
          }
        }
        return std::vector<TD>{ga, gb};
      });
  return {u, v};
}

std::vector<TD> inputs() { return {gradcheck::uniform({2, 3}, 11), gradcheck::uniform({2, 3}, 12)}; }

}  // namespace

TEST_CASE("record_multi: every output points at one node, which runs once") {
  auto a = gradcheck::uniform({2, 3}, 1), b = gradcheck::uniform({2, 3}, 2);
  a.requires_grad_();
  b.requires_grad_();
  auto calls = std::make_shared<Calls>();
  auto out = two_out(a, b, calls);
  CHECK(out[0].grad_fn_name() == "two_out");
  CHECK(out[1].grad_fn_name() == "two_out");
  CHECK(out[0].impl()->meta->grad_fn == out[1].impl()->meta->grad_fn);
  CHECK(out[0].impl()->meta->output_nr == 0);
  CHECK(out[1].impl()->meta->output_nr == 1);
  // Both outputs, each reached through two paths: still one run, with both gradients.
  auto loss = gr::sum(out[0] * out[1] + out[0] + out[1] * 3.0);
  loss.backward();
  CHECK(calls->runs == 1);
  CHECK(calls->got_u);
  CHECK(calls->got_v);
  // d/da (a·b·(a² + b) + a·b + 3(a² + b)) = b(a² + b) + 2a²b + b + 6a
  auto av = a.to_vector(), bv = b.to_vector(), ga = a.grad().to_vector();
  for (size_t i = 0; i < av.size(); ++i) {
    const double x = av[i], y = bv[i];
    CHECK_CLOSE(ga[i], y * (x * x + y) + 2 * x * x * y + y + 6 * x, 1e-13);
  }
}

TEST_CASE("record_multi: an output the loss does not use gets an undefined gradient; unused node does not run") {
  auto a = gradcheck::uniform({4}, 3), b = gradcheck::uniform({4}, 4);
  a.requires_grad_();
  b.requires_grad_();
  auto calls = std::make_shared<Calls>();
  auto out = two_out(a, b, calls);
  gr::sum(out[1]).backward();  // only v
  CHECK(calls->runs == 1);
  CHECK_FALSE(calls->got_u);
  CHECK(calls->got_v);
  CHECK(b.grad().to_vector() == std::vector<double>(4, 1.0));
  // A loss that reaches neither output through a gradient-carrying path: the node never runs.
  auto calls2 = std::make_shared<Calls>();
  auto out2 = two_out(a, b, calls2);
  auto other = gr::sum(a * 2.0);
  other.backward();
  CHECK(calls2->runs == 0);
}

TEST_CASE("record_multi gradients in double: one output, both, one output twice, the second output as the root") {
  using gradcheck::Case;
  gradcheck::check_all({
      Case{"only u", [](const std::vector<TD>& x) { return two_out(x[0], x[1])[0]; }, inputs()},
      Case{"only v", [](const std::vector<TD>& x) { return two_out(x[0], x[1])[1]; }, inputs()},
      Case{"both", [](const std::vector<TD>& x) {
             auto o = two_out(x[0], x[1]);
             return o[0] * 2.0 - o[1];
           }, inputs()},
      Case{"u twice", [](const std::vector<TD>& x) {
             auto o = two_out(x[0], x[1]);
             return o[0] * o[0] + o[0];
           }, inputs()},
      Case{"both, through each other", [](const std::vector<TD>& x) {
             auto o = two_out(x[0], x[1]);
             auto w = o[0] * o[1];
             return w + o[0];
           }, inputs()},
      Case{"only b differentiable", [](const std::vector<TD>& x) {
             auto o = two_out(x[0], x[1]);
             return o[0] + o[1];
           }, inputs(), {false, true}},
  });
}

TEST_CASE("record_multi: retain_grad on each output, and a chain of multi-output nodes") {
  auto a = gradcheck::uniform({3}, 5), b = gradcheck::uniform({3}, 6);
  a.requires_grad_();
  b.requires_grad_();
  auto o = two_out(a, b);
  o[0].retain_grad();
  o[1].retain_grad();
  auto o2 = two_out(o[0], o[1]);  // consumes both outputs of the first node
  gr::sum(o2[0] * 3.0 + o2[1]).backward();
  // L = 3uv + u² + v: dL/du = 3v + 2u, dL/dv = 3u + 1
  auto u = o[0].detach().to_vector(), v = o[1].detach().to_vector();
  auto gu = o[0].grad().to_vector(), gv = o[1].grad().to_vector();
  for (size_t i = 0; i < u.size(); ++i) {
    CHECK_CLOSE(gu[i], 3 * v[i] + 2 * u[i], 1e-13);
    CHECK_CLOSE(gv[i], 3 * u[i] + 1, 1e-13);
  }
}

TEST_CASE("record_multi: nothing recorded without grad; bad outputs throw naming the op") {
  auto a = gradcheck::uniform({2}, 7), b = gradcheck::uniform({2}, 8);
  auto o = two_out(a, b);
  CHECK_FALSE(o[0].requires_grad());
  a.requires_grad_();
  {
    gr::NoGradGuard ng;
    CHECK_FALSE(two_out(a, b)[1].requires_grad());
  }
  auto fn = [](const std::vector<TD>&, const std::vector<bool>&) { return std::vector<TD>{TD(), TD()}; };
  TD u = TD::zeros({2});
  CHECK_GR_ERROR(gr::autograd::record_multi<double>({u, u}, "dup_op", {a, b}, fn), "dup_op", "outputs 0 and 1",
                 "same tensor");
  CHECK_GR_ERROR(gr::autograd::record_multi<double>({u, a}, "leaf_op", {a, b}, fn), "leaf_op", "output 1",
                 "already requires grad");
  CHECK_GR_ERROR(gr::autograd::record_multi<double>({u, TD()}, "undef_op", {a, b}, fn), "undef_op", "output 1",
                 "undefined");
  // A backward returning the wrong number of gradients is caught at backward time.
  TD p = TD::zeros({2}), q = TD::zeros({2});
  gr::autograd::record_multi<double>({p, q}, "short_op", {a, b},
                                     [](const std::vector<TD>&, const std::vector<bool>&) { return std::vector<TD>{}; });
  CHECK_GR_ERROR(gr::sum(p).backward(), "backward", "short_op", "returned 0 gradients for 2 inputs");
}

TEST_CASE("split and chunk record one node; their gradient writes every piece's slice") {
  auto x = gradcheck::uniform({3, 5}, 9);
  x.requires_grad_();
  auto parts = gr::split(x, 2, 1);  // widths 2, 2, 1
  REQUIRE(parts.size() == 3);
  for (auto& p : parts) {
    CHECK(p.grad_fn_name() == "split");
    CHECK(p.shares_storage(x));
    CHECK(p.impl()->meta->grad_fn == parts[0].impl()->meta->grad_fn);
  }
  // The middle piece unused: its slice of the gradient is zero, the others carry their own factors.
  (gr::sum(parts[0] * 2.0) + gr::sum(parts[2] * 5.0)).backward();
  auto g = x.grad().to_vector();
  for (int64_t r = 0; r < 3; ++r)
    for (int64_t c = 0; c < 5; ++c) CHECK(g[size_t(r * 5 + c)] == (c < 2 ? 2.0 : c < 4 ? 0.0 : 5.0));
  using gradcheck::Case;
  gradcheck::check_all({
      Case{"split sizes, all used", [](const std::vector<TD>& v) {
             auto p = gr::split(v[0], std::vector<int64_t>{1, 3, 2}, 0);
             return gr::cat({p[2] * p[2], p[0] * 3.0, p[1]}, 0);
           }, {gradcheck::uniform({6, 2}, 13)}},
      Case{"chunk, one piece twice, one unused", [](const std::vector<TD>& v) {
             auto p = gr::chunk(v[0], 3, -1);
             return p[0] * p[2] + p[0];
           }, {gradcheck::uniform({2, 6}, 14)}},
  });
}
