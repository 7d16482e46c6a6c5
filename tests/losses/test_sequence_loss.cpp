// CREStereo's L1 sequence loss: a hand-computed case (weights γ^(n−1−i) over the whole list, both channels, mean
// over all elements, soft validity), its gradient in double, and the argument / non-finite errors.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <gatedrccb/losses/sequence_loss.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TD = gr::Tensor<double>;

TEST_CASE("sequence_loss: a hand-computed case") {
  // N = 1, 1×2 pixels; gt disparity (3, 5), vertical target 0.
  const TD gt = TD::from_vector({1, 1, 1, 2}, {3, 5});
  const TD p0 = TD::from_vector({1, 2, 1, 2}, {1, 5, 0.5, -1});   // |err| = 2, 0, 0.5, 1
  const TD p1 = TD::from_vector({1, 2, 1, 2}, {3.5, 4, 0, 2});    // |err| = 0.5, 1, 0, 2
  // mean over 4 elements: p0 3.5/4, p1 3.5/4; weights 0.8 and 1.
  CHECK(gr::losses::sequence_loss<double>({p0, p1}, gt).item() == doctest::Approx(0.8 * 0.875 + 0.875).epsilon(1e-14));
  // Soft validity (0.5, 0) over both channels: p0 (2·0.5 + 0.5·0.5)/4, p1 (0.5·0.5 + 0)/4; still divided by 4.
  const TD valid = TD::from_vector({1, 1, 1, 2}, {0.5, 0});
  CHECK(gr::losses::sequence_loss<double>({p0, p1}, gt, valid).item() ==
        doctest::Approx(0.8 * 1.25 / 4 + 0.25 / 4).epsilon(1e-14));
  // γ runs over the whole list: with three predictions the first gets γ².
  CHECK(gr::losses::sequence_loss<double>({p0, p1, p1}, gt, {}, 0.5).item() ==
        doctest::Approx(0.25 * 0.875 + 0.5 * 0.875 + 0.875).epsilon(1e-14));
  // A two-channel ground truth supplies the vertical target.
  const TD gt2 = TD::from_vector({1, 2, 1, 2}, {3, 5, 1, 1});  // |p1 − gt2| = 0.5, 1, 1, 1
  CHECK(gr::losses::sequence_loss<double>({p1}, gt2).item() == doctest::Approx(3.5 / 4).epsilon(1e-14));
}

TEST_CASE("sequence_loss: gradient with respect to every prediction (double, central differences)") {
  const TD gt = gradcheck::uniform({2, 1, 3, 4}, 5, 0, 4);
  const TD valid = gradcheck::uniform({2, 1, 3, 4}, 6, 0.2, 1);
  gradcheck::check_all({{"sequence_loss",
                         [&](const std::vector<TD>& x) { return gr::losses::sequence_loss<double>({x[0], x[1], x[2]}, gt, valid); },
                         {gradcheck::uniform({2, 2, 3, 4}, 1, -1, 5), gradcheck::uniform({2, 2, 3, 4}, 2, -1, 5),
                          gradcheck::uniform({2, 2, 3, 4}, 3, -1, 5)}}});
}

TEST_CASE("sequence_loss: bad arguments and non-finite values throw naming the op and the shapes") {
  const TD gt = TD::zeros({1, 1, 2, 3}), p = TD::zeros({1, 2, 2, 3});
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({}, gt), "sequence_loss", "no predictions");
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({TD::zeros({1, 2, 2, 4})}, gt), "sequence_loss", "prediction 0",
                 "[1,2,2,4]", "[1,2,2,3]");
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({p}, TD::zeros({1, 3, 2, 3})), "sequence_loss", "[1,3,2,3]");
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({p}, gt, TD::zeros({1, 2, 2, 3})), "sequence_loss", "valid [1,2,2,3]");
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({p}, gt, {}, 0.0), "sequence_loss", "gamma");
  TD bad = TD::zeros({1, 1, 2, 3});
  bad.data()[4] = std::numeric_limits<double>::quiet_NaN();
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({p}, bad), "sequence_loss", "disparity", "non-finite");
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({p}, gt, bad), "sequence_loss", "valid", "non-finite");
  TD pinf = TD::zeros({1, 2, 2, 3});
  pinf.data()[1] = std::numeric_limits<double>::infinity();
  CHECK_GR_ERROR(gr::losses::sequence_loss<double>({p, pinf}, gt), "sequence_loss", "prediction 1 of 2", "non-finite");
}
