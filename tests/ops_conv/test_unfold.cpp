// unfold (F.unfold): hand-computed columns, a naive reference with padding/stride/dilation, gradients, errors.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/unfold.hpp>

#include "gradcheck.hpp"

using gatedrccb::Int2;
using TD = gatedrccb::Tensor<double>;
using TF = gatedrccb::Tensor<float>;

TEST_CASE("unfold: 2x2 patches of a 3x3 image") {
  TF x = TF::from_vector({1, 1, 3, 3}, {1, 2, 3, 4, 5, 6, 7, 8, 9});
  TF u = gatedrccb::unfold(x, 2);
  CHECK(u.shape() == gatedrccb::Shape{1, 4, 4});
  CHECK(u.to_vector() == std::vector<float>{1, 2, 4, 5, 2, 3, 5, 6, 4, 5, 7, 8, 5, 6, 8, 9});
  // padding 1, stride 2, kernel 1: the corners of the padded grid are zeros, the rest the image's even pixels.
  TF v = gatedrccb::unfold(x, 1, 1, 1, 2);
  CHECK(v.shape() == gatedrccb::Shape{1, 1, 9});
  CHECK(v.to_vector() == std::vector<float>{0, 0, 0, 0, 5, 0, 0, 0, 0});
}

TEST_CASE("unfold: matches the naive definition across options") {
  struct C {
    gatedrccb::Shape x;
    Int2 k, d, p, s;
  };
  const std::vector<C> cs = {{{1, 2, 5, 6}, 3, 1, 0, 1},         {{2, 1, 5, 6}, {2, 3}, 1, 1, 1},
                             {{1, 3, 7, 6}, 3, 2, {2, 1}, {2, 1}}, {{1, 2, 4, 9}, {1, 5}, 1, {0, 2}, {1, 3}},
                             {{1, 1, 1, 1}, 1, 1, 0, 1},         {{1, 2, 1, 1}, 3, 1, 1, 1}};
  uint64_t seed = 3;
  for (const auto& c : cs) {
    TD x = gradcheck::uniform(c.x, seed++);
    TD u = gatedrccb::unfold(x, c.k, c.d, c.p, c.s);
    const int64_t N = c.x[0], Ch = c.x[1], H = c.x[2], W = c.x[3];
    const int64_t Ho = (H + 2 * c.p.h - c.d.h * (c.k.h - 1) - 1) / c.s.h + 1;
    const int64_t Wo = (W + 2 * c.p.w - c.d.w * (c.k.w - 1) - 1) / c.s.w + 1;
    REQUIRE(u.shape() == gatedrccb::Shape{N, Ch * c.k.h * c.k.w, Ho * Wo});
    auto xv = x.to_vector(), uv = u.to_vector();
    for (int64_t n = 0; n < N; ++n)
      for (int64_t ch = 0; ch < Ch; ++ch)
        for (int64_t i = 0; i < c.k.h; ++i)
          for (int64_t j = 0; j < c.k.w; ++j)
            for (int64_t oh = 0; oh < Ho; ++oh)
              for (int64_t ow = 0; ow < Wo; ++ow) {
                const int64_t ih = oh * c.s.h - c.p.h + i * c.d.h, iw = ow * c.s.w - c.p.w + j * c.d.w;
                const double want =
                    (ih < 0 || ih >= H || iw < 0 || iw >= W) ? 0.0 : xv[size_t(((n * Ch + ch) * H + ih) * W + iw)];
                const int64_t row = (ch * c.k.h + i) * c.k.w + j;
                REQUIRE(uv[size_t((n * Ch * c.k.h * c.k.w + row) * Ho * Wo + oh * Wo + ow)] == want);
              }
    gradcheck::check_all({{"unfold", [c](const std::vector<TD>& v) { return gatedrccb::unfold(v[0], c.k, c.d, c.p, c.s); },
                           {x}}});
  }
}

TEST_CASE("unfold: bad arguments name the op and the shape") {
  CHECK_GR_ERROR(gatedrccb::unfold(TF::zeros({3, 4, 4}), 2), "unfold:", "[3,4,4]");
  CHECK_GR_ERROR(gatedrccb::unfold(TF::zeros({1, 3, 4, 4}), 5), "unfold:", "[1,3,4,4]", "smaller than");
  CHECK_GR_ERROR(gatedrccb::unfold(TF::zeros({1, 3, 4, 4}), 2, 1, 0, 0), "unfold:", "stride");
  CHECK_GR_ERROR(gatedrccb::unfold(TF::zeros({1, 3, 4, 4}), 0), "unfold:", "kernel_size");
}
