// ops/checkpoint.hpp: gradient checkpointing.
//   - gradients through two checkpointed applications of one block (shared weights) equal the plain graph's;
//   - central differences in double for the inputs and the weights (tests/common/gradcheck.hpp);
//   - the node saves only its inputs: the block's intermediate tensors are freed after the forward;
//   - weights-only: an input without grad still gives the weights their gradient; no grad mode: fn only;
//   - fn returning nothing is a gatedrccb::Error naming checkpoint; so is a backward after an input or a weight was
//     written in place (the recomputation would read other values).
#include <doctest/doctest.h>

#include <memory>
#include <string>
#include <vector>

#include <gatedrccb/core/autograd.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/checkpoint.hpp>
#include <gatedrccb/ops/matmul.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/unary.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TD = gr::Tensor<double>;

namespace {

// One block: h' = tanh(h·W) ⊙ h + h·W (two outputs: h' and h·W), reading W as a captured parameter.
gr::CheckpointFn<double> block(const TD& W) {
  return [W](const std::vector<TD>& in) {
    const TD hw = gr::matmul(in[0], W);
    return std::vector<TD>{gr::tanh(hw) * in[0] + hw, hw};
  };
}

TD loss_plain(const TD& h0, const TD& W) {
  auto f = block(W);
  auto a = f({h0});
  auto b = f({a[0]});
  return gr::sum(b[0] * b[0]) + gr::sum(a[1]);
}

TD loss_ckpt(const TD& h0, const TD& W) {
  auto f = block(W);
  auto a = gr::checkpoint<double>(f, {h0}, {W});
  auto b = gr::checkpoint<double>(f, {a[0]}, {W});
  return gr::sum(b[0] * b[0]) + gr::sum(a[1]);
}

}  // namespace

TEST_CASE("checkpoint: two blocks with shared weights give the plain graph's gradients") {
  const TD h = gradcheck::uniform({3, 4}, 1, -1, 1), w = gradcheck::uniform({4, 4}, 2, -0.5, 0.5);
  TD h1 = h.detach().clone(), w1 = w.detach().clone(), h2 = h.detach().clone(), w2 = w.detach().clone();
  h1.requires_grad_(), w1.requires_grad_(), h2.requires_grad_(), w2.requires_grad_();
  const TD lp = loss_plain(h1, w1), lc = loss_ckpt(h2, w2);
  CHECK(lp.item() == lc.item());  // the forward is the same computation
  lp.backward();
  lc.backward();
  const auto gp = h1.grad().to_vector(), gc = h2.grad().to_vector();
  for (size_t i = 0; i < gp.size(); ++i) CHECK(gc[i] == doctest::Approx(gp[i]).epsilon(1e-12));
  const auto wp = w1.grad().to_vector(), wc = w2.grad().to_vector();
  for (size_t i = 0; i < wp.size(); ++i) CHECK(wc[i] == doctest::Approx(wp[i]).epsilon(1e-12));
}

TEST_CASE("checkpoint: central differences for the input and the weights") {
  gradcheck::check_all({{"checkpoint",
                         [](const std::vector<TD>& x) { return loss_ckpt(x[0], x[1]); },
                         {gradcheck::uniform({2, 3}, 3, -1, 1), gradcheck::uniform({3, 3}, 4, -0.5, 0.5)}}});
}

TEST_CASE("checkpoint: the node keeps the inputs, not the block's intermediate tensors") {
  TD h = gradcheck::uniform({2, 3}, 5, -1, 1), w = gradcheck::uniform({3, 3}, 6, -0.5, 0.5);
  h.requires_grad_(), w.requires_grad_();
  std::weak_ptr<void> inner;  // the storage of h·W
  auto f = [&](const std::vector<TD>& in) {
    const TD hw = gr::matmul(in[0], w);
    inner = hw.impl()->storage;
    return std::vector<TD>{hw * hw};
  };
  auto out = gr::checkpoint<double>(f, {h}, {w});
  CHECK(inner.expired());  // h·W, which a plain graph keeps for the product's backward, is gone
  {
    const auto plain = f({h});
    CHECK_FALSE(inner.expired());  // (the plain graph does keep it)
  }
  CHECK(out[0].requires_grad());
  gr::sum(out[0]).backward();
  CHECK(h.grad().defined());
  CHECK(w.grad().defined());
}

TEST_CASE("checkpoint: weights only, no grad mode, and errors") {
  TD h = gradcheck::uniform({2, 3}, 7, -1, 1), w = gradcheck::uniform({3, 3}, 8, -0.5, 0.5);
  w.requires_grad_();
  auto out = gr::checkpoint<double>(block(w), {h}, {w});
  gr::sum(out[0]).backward();
  REQUIRE(w.grad().defined());
  CHECK_FALSE(h.grad().defined());
  {
    gr::NoGradGuard ng;
    auto o = gr::checkpoint<double>(block(w), {h}, {w});
    CHECK_FALSE(o[0].requires_grad());
  }
  try {
    gr::checkpoint<double>([](const std::vector<TD>&) { return std::vector<TD>{}; }, {h}, {w});
    FAIL("no error");
  } catch (const gr::Error& e) {
    CHECK(std::string(e.what()).find("checkpoint") != std::string::npos);
  }
}

TEST_CASE("checkpoint: backward refuses an input or a weight written in place after the forward") {
  for (int which = 0; which < 2; ++which) {
    TD h = gradcheck::uniform({2, 3}, 9, -1, 1), w = gradcheck::uniform({3, 3}, 10, -0.5, 0.5);
    h.requires_grad_(), w.requires_grad_();
    auto out = gr::checkpoint<double>(block(w), {h}, {w});
    TD& written = which == 0 ? h : w;
    written.data()[0] += 1.0;  // an in-place write as the library's writers do it: through data(), then one bump
    written.bump_version();
    try {
      gr::sum(out[0]).backward();
      FAIL("no error");
    } catch (const gr::Error& e) {
      CHECK(std::string(e.what()).find("checkpoint") != std::string::npos);
    }
  }
}
