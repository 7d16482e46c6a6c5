// Depth files for evaluation: 16-bit PNG metres×256, .npy, .npz; validation errors name the file.
#include <doctest/doctest.h>

#ifdef GATEDRCCB_WITH_IO
#include <unistd.h>

#include <cmath>
#include <cstdlib>

#include <gatedrccb/eval/depth_files.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace ev = gatedrccb::eval;
using TF = gr::Tensor<float>;

TEST_CASE("load_depth_map: PNG metres x 256, npy, 2-D or 1xHxW; find_depth_file prefers .npy") {
  char tmpl[] = "/tmp/gatedrccb-depthfiles-XXXXXX";
  REQUIRE(::mkdtemp(tmpl) != nullptr);
  const std::string d = tmpl;
  gr::io::save_png16(d + "/000001.png", TF::from_vector({1, 2, 2}, {0, 256, 512 + 64, 65535}));
  TF a = ev::load_depth_map(d + "/000001.png");
  CHECK(a.shape() == gr::Shape{1, 2, 2});
  CHECK(a.to_vector() == std::vector<float>{0, 1, 2.25f, 65535.f / 256});
  CHECK(ev::find_depth_file(d, "000001") == d + "/000001.png");
  gr::io::save_npy(d + "/000001.npy", TF::from_vector({2, 3}, {1, 2, 3, 4, 5, 6}));
  CHECK(ev::find_depth_file(d, "000001") == d + "/000001.npy");
  TF b = ev::load_depth_map(d + "/000001.npy");
  CHECK(b.shape() == gr::Shape{1, 2, 3});
  CHECK(b.to_vector()[5] == 6.f);

  gr::io::save_png8(d + "/x8.png", TF::zeros({1, 2, 2}));
  CHECK_GR_ERROR(ev::load_depth_map(d + "/x8.png"), "load_depth_map:", "x8.png", "16-bit");
  gr::io::save_png16(d + "/rgb.png", TF::zeros({3, 2, 2}));
  CHECK_GR_ERROR(ev::load_depth_map(d + "/rgb.png"), "load_depth_map:", "rgb.png", "one channel");
  gr::io::save_npy(d + "/nan.npy", TF::from_vector({1, 2}, {1, std::nanf("")}));
  CHECK_GR_ERROR(ev::load_depth_map(d + "/nan.npy"), "load_depth_map:", "nan.npy", "element 1");
  gr::io::save_npy(d + "/neg.npy", TF::from_vector({1, 2}, {1, -2}));
  CHECK_GR_ERROR(ev::load_depth_map(d + "/neg.npy"), "load_depth_map:", "neg.npy", "-2");
  gr::io::save_npy(d + "/cube.npy", TF::zeros({2, 2, 2}));
  CHECK_GR_ERROR(ev::load_depth_map(d + "/cube.npy"), "load_depth_map:", "cube.npy", "[2,2,2]");
  CHECK_GR_ERROR(ev::load_depth_map(d + "/a.exr"), "load_depth_map:", "a.exr");
  CHECK_GR_ERROR(ev::find_depth_file(d, "000002"), "find_depth_file:", "000002.npy", "000002.png");
}
#endif
