// grid_sample's backward reads the saved grid (always) and the saved input (for the grid's gradient): a write into
// either between forward and backward must throw, naming grid_sample, instead of using the new values.
#include <doctest/doctest.h>

#include <gatedrccb/ops/grid_sample.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TD = gr::Tensor<double>;

TEST_CASE("grid_sample: backward after an in-place write into the saved grid or input throws") {
  for (int which = 0; which < 3; ++which) {
    CAPTURE(which);
    TD x = gradcheck::uniform({1, 2, 4, 5}, 1).requires_grad_();
    TD g = gradcheck::uniform({1, 3, 3, 2}, 2);  // in [-1, 1): inside the image
    g.requires_grad_();
    TD loss = gr::sum(gr::grid_sample(x, g, gr::SampleMode::Bilinear, gr::PaddingMode::Zeros, false));
    if (which == 2) {
      loss.backward();  // no write: backward works and reaches both
      CHECK(x.grad().defined());
      CHECK(g.grad().defined());
      continue;
    }
    TD& t = which == 0 ? g : x;
    std::fill_n(t.data(), t.numel(), 0.25);  // as an optimizer step writes
    t.bump_version();
    CHECK_GR_ERROR(loss.backward(), "modified by an inplace operation", "saved by 'grid_sample'");
  }
}
