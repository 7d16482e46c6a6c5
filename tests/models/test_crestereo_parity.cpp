// Agreement with the public PyTorch port of CREStereo (fixtures/, written by scripts/crestereo_fixtures.py with the
// port): the same formula weights (exact in float16) and images on both sides, 72×104 (a multiple of 8, not of 16),
// 4 iterations. The target: disparity within 1e-3 px max and 1e-4 px mean for one and two passes; every
// training-mode prediction (all levels) is checked to the same bounds.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/models/crestereo.hpp>
#include <gatedrccb/models/crestereo_infer.hpp>

#include "formula_weights.hpp"
#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {

TF fixture(const std::string& name) {
  return gr::io::load_npy<float>(std::string(GATEDRCCB_TESTS_DIR) + "/models/fixtures/" + name);
}

// Max and mean |a − b| over channel 0 (the disparity) and over both channels.
void check_close(const TF& got, const TF& want, const char* what) {
  INFO(what);
  REQUIRE(got.shape() == want.shape());
  double mx = 0, sum = 0, mx0 = 0, sum0 = 0;
  const int64_t plane = want.size(2) * want.size(3);
  for (int64_t i = 0; i < want.numel(); ++i) {
    const double d = std::abs(double(got.data()[i]) - double(want.data()[i]));
    REQUIRE(std::isfinite(d));
    mx = std::max(mx, d);
    sum += d;
    if ((i / plane) % 2 == 0) {
      mx0 = std::max(mx0, d);
      sum0 += d;
    }
  }
  const double mean = sum / double(want.numel()), mean0 = sum0 / double(want.numel() / 2);
  MESSAGE(std::string(what) << ": disparity max " << mx0 << " px, mean " << mean0 << " px (both channels: max " << mx << ", mean "
               << mean << ")");
  CHECK(mx0 <= 1e-3);
  CHECK(mean0 <= 1e-4);
  CHECK(mx <= 1e-3);
  CHECK(mean <= 1e-4);
}

struct Fixture {
  gr::models::CREStereo<float> model;
  TF left = formula::image<float>(72, 104, 0), right = formula::image<float>(72, 104, 4);
  Fixture() { formula::set_weights(model); }
};

}  // namespace

TEST_CASE("CREStereo agrees with the PyTorch port: one pass, two passes, every training prediction") {
  Fixture f;
  check_close(gr::models::crestereo_infer(f.model, f.left, f.right, 4, 1), fixture("onepass_iters4.npy"),
              "one pass, 4 iterations");
  check_close(gr::models::crestereo_infer(f.model, f.left, f.right, 4, 2), fixture("twopass_iters4.npy"),
              "two passes, 4 iterations each");
  {
    gr::NoGradGuard ng;
    f.model.eval();
    const gr::Int2 half{36, 52};
    const TF pass1 = f.model.forward(gr::interpolate(f.left, half, gr::InterpMode::Bilinear, true),
                                     gr::interpolate(f.right, half, gr::InterpMode::Bilinear, true), 4)[0];
    check_close(pass1, fixture("twopass_pass1.npy"), "two passes: the half-size pass");
    f.model.train();
  }
  const auto preds = f.model.forward(f.left, f.right, 2);
  REQUIRE(preds.size() == 4);
  const char* names[] = {"training prediction 0 (1/16)", "training prediction 1 (1/8)", "training prediction 2 (1/4)",
                         "training prediction 3 (1/4)"};
  for (size_t i = 0; i < preds.size(); ++i)
    check_close(preds[i].detach(), fixture("train_iters2_" + std::to_string(i) + ".npy"), names[i]);
}
