// The pure parts of `gatedrccb infer` (examples/gatedrccb/infer_util.hpp, progress.hpp) and the scale bar
// (viz/scale_bar.hpp): --size parsing, the pair list and output names, the input reader's channel order and value
// range, padding and cropping, the KITTI 16-bit encoding, the progress line.
// The tool's headers are included by relative path (the tool is not a library target).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/io/image.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/io/pfm.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/viz/scale_bar.hpp>

#include "../../examples/gatedrccb/infer_util.hpp"
#include "../../examples/gatedrccb/progress.hpp"
#include "../io_files/io_test_util.hpp"
#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace io = gatedrccb::io;
namespace inf = gatedrccb_cli::infer;
using iotest::tmp_path;

TEST_CASE("infer --size: HxW, multiples of 8") {
  CHECK_FALSE(inf::parse_size("").given());
  const auto a = inf::parse_size("384x1248");
  CHECK(a.h == 384);
  CHECK(a.w == 1248);
  const auto b = inf::parse_size("8X16");
  CHECK(b.h == 8);
  CHECK(b.w == 16);
  CHECK_GR_ERROR(inf::parse_size("384x1250"), "infer", "--size 384x1250", "multiples of 8");
  CHECK_GR_ERROR(inf::parse_size("380x1248"), "--size 380x1248", "multiples of 8");
  CHECK_GR_ERROR(inf::parse_size("0x8"), "--size 0x8", "positive multiples");
  CHECK_GR_ERROR(inf::parse_size("-8x8"), "--size '-8x8'", "height '-8' is not a positive integer");
  CHECK_GR_ERROR(inf::parse_size("8x-8"), "width '-8'");
  CHECK_GR_ERROR(inf::parse_size("384"), "--size '384'", "expected HxW");
  CHECK_GR_ERROR(inf::parse_size("384x"), "width ''");
  CHECK_GR_ERROR(inf::parse_size("x8"), "height ''");
  CHECK_GR_ERROR(inf::parse_size("8x8x8"), "width '8x8'");
  CHECK_GR_ERROR(inf::parse_size("8.0x8"), "height '8.0'");
  CHECK_GR_ERROR(inf::parse_size("99999999999x8"), "height '99999999999'");
}

TEST_CASE("infer: file stems and extensions") {
  CHECK(inf::file_stem("a/b/im0.png") == "im0");
  CHECK(inf::file_stem("im0.PNG") == "im0");
  CHECK(inf::file_stem("a.b/c") == "c");
  CHECK(inf::file_stem("x/000000_10.tar.gz") == "000000_10.tar");
  CHECK(inf::file_stem("x/.hidden") == ".hidden");
  CHECK(inf::lower_extension("a/B.PFM") == ".pfm");
  CHECK(inf::lower_extension("a.b/c") == "");
  CHECK(inf::lower_extension("c.npy") == ".npy");
}

TEST_CASE("infer --list: comments, blank lines, relative paths, repeated stems named by line") {
  const std::string text =
      "# Middlebury\n"
      "\n"
      "Adirondack/im0.png Adirondack/im1.png\r\n"
      "   # indented comment\n"
      "Jadeplant/im0.png\t/abs/Jadeplant/im1.png\n"
      "  kitti/000000_10.png   kitti_r/000000_10.png  \n"
      "/abs/Motorcycle/im0.png Motorcycle/im1.png";  // no final line end
  const auto p = inf::parse_pair_list(text, "/data/lists/mb.txt");
  REQUIRE(p.size() == 4);
  CHECK(p[0].left == "/data/lists/Adirondack/im0.png");
  CHECK(p[0].right == "/data/lists/Adirondack/im1.png");
  CHECK(p[0].line == 3);
  CHECK(p[0].name == "0003_im0");
  CHECK(p[1].right == "/abs/Jadeplant/im1.png");
  CHECK(p[1].name == "0005_im0");
  CHECK(p[2].left == "/data/lists/kitti/000000_10.png");
  CHECK(p[2].name == "000000_10");  // a stem nobody else has keeps its name
  CHECK(p[3].left == "/abs/Motorcycle/im0.png");
  CHECK(p[3].right == "/data/lists/Motorcycle/im1.png");
  CHECK(p[3].line == 7);
  CHECK(p[3].name == "0007_im0");
  // A list in the current folder: paths stay as written.
  const auto q = inf::parse_pair_list("l.png r.png\n", "list.txt");
  REQUIRE(q.size() == 1);
  CHECK(q[0].left == "l.png");
  CHECK(q[0].name == "l");
  // Errors name the list and the line.
  CHECK_GR_ERROR(inf::parse_pair_list("a.png b.png\nc.png\n", "x/list.txt"), "infer", "x/list.txt:2",
                 "expected 'left right'", "got 1 field");
  CHECK_GR_ERROR(inf::parse_pair_list("a b c\n", "l.txt"), "l.txt:1", "got 3 fields");
  CHECK_GR_ERROR(inf::parse_pair_list("# only\n\n", "e.txt"), "e.txt", "holds no pairs");
  CHECK_GR_ERROR(inf::parse_pair_list("", "e.txt"), "holds no pairs");
  // A name that repeats even after renaming.
  CHECK_GR_ERROR(inf::parse_pair_list("a/im0.png a/im1.png\n0001_im0.png b.png\nc/im0.png c/im1.png\n", "d.txt"),
                 "d.txt", "lines 1 and 2", "'0001_im0'");
  // The file reader.
  iotest::write_bytes(tmp_path("list.txt"), "l.png r.png\n");
  const auto f = inf::read_pair_list(tmp_path("list.txt"));
  REQUIRE(f.size() == 1);
  CHECK(f[0].left == iotest::tmp_dir() + "/l.png");
  CHECK_GR_ERROR(inf::read_pair_list(tmp_path("nolist.txt")), "infer", "nolist.txt", "cannot open");
}

TEST_CASE("infer: image channels to BGR, 16-bit scaled to 0..255") {
  // 3×1×2 RGB: pixel 0 = (10, 20, 30), pixel 1 = (40, 50, 60).
  const auto rgb = Tensor<float>::from_vector({3, 1, 2}, {10, 40, 20, 50, 30, 60});
  CHECK(inf::image_to_bgr(rgb, 8, "x").to_vector() == std::vector<float>{30, 60, 20, 50, 10, 40});
  const auto rgba = Tensor<float>::from_vector({4, 1, 2}, {10, 40, 20, 50, 30, 60, 255, 0});
  CHECK(inf::image_to_bgr(rgba, 8, "x").to_vector() == std::vector<float>{30, 60, 20, 50, 10, 40});
  const auto grey = Tensor<float>::from_vector({1, 1, 2}, {7, 9});
  CHECK(inf::image_to_bgr(grey, 8, "x").to_vector() == std::vector<float>{7, 9, 7, 9, 7, 9});
  const auto ga = Tensor<float>::from_vector({2, 1, 2}, {7, 9, 255, 255});
  CHECK(inf::image_to_bgr(ga, 8, "x").to_vector() == std::vector<float>{7, 9, 7, 9, 7, 9});
  const auto g16 = Tensor<float>::from_vector({1, 1, 3}, {0, 257, 65535});
  const auto b16 = inf::image_to_bgr(g16, 16, "x").to_vector();
  CHECK(b16[0] == 0);
  CHECK_CLOSE(b16[1], 1.0, 1e-6);
  CHECK_CLOSE(b16[2], 255.0, 1e-6);
  CHECK_GR_ERROR(inf::image_to_bgr(Tensor<float>::zeros({5, 1, 1}), 8, "f.png"), "infer", "f.png", "[5,1,1]");
  CHECK_GR_ERROR(inf::image_to_bgr(grey, 12, "f.png"), "f.png", "bit depth 12");
}

TEST_CASE("infer: load_stereo_image per format") {
  const auto rgb = Tensor<float>::from_vector({3, 1, 2}, {10, 40, 20, 50, 30, 60});
  const std::vector<float> bgr{30, 60, 20, 50, 10, 40};
  io::save_png8(tmp_path("in8.png"), rgb);
  CHECK(inf::load_stereo_image(tmp_path("in8.png")).to_vector() == bgr);
  // 16-bit PNG: 65535 -> 255, 257·k -> k.
  io::save_png16(tmp_path("in16.png"), rgb * 257.0f);
  const auto p16 = inf::load_stereo_image(tmp_path("in16.png")).to_vector();
  for (size_t i = 0; i < bgr.size(); ++i) CHECK_CLOSE(p16[i], bgr[i], 1e-6);
  io::save_png16(tmp_path("in16max.png"), Tensor<float>::full({1, 1, 1}, 65535));
  CHECK_CLOSE(inf::load_stereo_image(tmp_path("in16max.png")).to_vector()[0], 255.0, 1e-6);
  // PFM: values as stored (no scaling), "PF" RGB -> BGR, "Pf" replicated; the extension is matched in any case.
  io::save_pfm(tmp_path("in.PFM"), rgb * 0.5f);
  CHECK(inf::load_stereo_image(tmp_path("in.PFM")).to_vector() == std::vector<float>{15, 30, 10, 25, 5, 20});
  io::save_pfm(tmp_path("g.pfm"), Tensor<float>::from_vector({1, 1, 2}, {300, -1}));
  CHECK(inf::load_stereo_image(tmp_path("g.pfm")).to_vector() == std::vector<float>{300, -1, 300, -1, 300, -1});
  // .npy: channel order and values unchanged, 3×H×W, H×W×3 or 1×3×H×W.
  io::save_npy(tmp_path("chw.npy"), rgb);
  CHECK(inf::load_stereo_image(tmp_path("chw.npy")).to_vector() == rgb.to_vector());
  io::save_npy(tmp_path("hwc.npy"), Tensor<float>::from_vector({1, 2, 3}, {10, 20, 30, 40, 50, 60}));
  CHECK(inf::load_stereo_image(tmp_path("hwc.npy")).to_vector() == rgb.to_vector());
  io::save_npy(tmp_path("nchw.npy"), gatedrccb::reshape(rgb, {1, 3, 1, 2}));
  CHECK(inf::load_stereo_image(tmp_path("nchw.npy")).to_vector() == rgb.to_vector());
  CHECK(inf::load_stereo_image(tmp_path("nchw.npy")).shape() == Shape{3, 1, 2});
  io::save_npy(tmp_path("bad.npy"), Tensor<float>::zeros({2, 4, 4}));
  CHECK_GR_ERROR(inf::load_stereo_image(tmp_path("bad.npy")), "infer", "bad.npy", "[2,4,4]");
  auto nan = rgb.clone();
  nan.data()[3] = std::numeric_limits<float>::quiet_NaN();
  io::save_npy(tmp_path("nan.npy"), nan);
  CHECK_GR_ERROR(inf::load_stereo_image(tmp_path("nan.npy")), "infer", "nan.npy", "element 3", "not finite");
  iotest::write_bytes(tmp_path("junk.png"), "not an image");
  CHECK_GR_ERROR(inf::load_stereo_image(tmp_path("junk.png")), "junk.png");
}

TEST_CASE("infer: pad to a multiple of 8 by edge replication, crop back") {
  // 1×1×5×6 -> 1×1×8×8; the new rows repeat row 4, the new columns column 5.
  const auto x = gradcheck::iota<float>({1, 1, 5, 6});
  const auto p = inf::pad_to_multiple(x);
  REQUIRE(p.shape() == Shape{1, 1, 8, 8});
  const auto v = p.to_vector();
  for (int64_t y = 0; y < 8; ++y)
    for (int64_t c = 0; c < 8; ++c) {
      CAPTURE(y);
      CAPTURE(c);
      CHECK(v[size_t(y * 8 + c)] == float(std::min<int64_t>(y, 4) * 6 + std::min<int64_t>(c, 5)));
    }
  CHECK(inf::crop_top_left(p, 5, 6).to_vector() == x.to_vector());
  CHECK(inf::crop_top_left(p, 5, 6).shape() == Shape{1, 1, 5, 6});
  // Already a multiple: the same tensor; 3 channels and batch 2 padded plane by plane.
  const auto m = gradcheck::iota<float>({1, 3, 16, 8});
  CHECK(inf::pad_to_multiple(m).shape() == Shape{1, 3, 16, 8});
  CHECK(inf::pad_to_multiple(m).to_vector() == m.to_vector());
  const auto b = inf::pad_to_multiple(gradcheck::iota<float>({2, 3, 9, 1}));
  CHECK(b.shape() == Shape{2, 3, 16, 8});
  CHECK(b.to_vector()[size_t(((1 * 3 + 2) * 16 + 15) * 8 + 7)] == float((1 * 3 + 2) * 9 + 8));
  CHECK_GR_ERROR(inf::crop_top_left(p, 9, 6), "crop_top_left", "[1,1,8,8]", "9x6");
  CHECK_GR_ERROR(inf::pad_to_multiple(Tensor<float>::zeros({3, 5, 5})), "pad_to_multiple", "[3,5,5]");
}

TEST_CASE("infer: KITTI 16-bit disparity encoding") {
  const float inf_ = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const auto d = Tensor<float>::from_vector(
      {2, 6}, {-1, 0, 0.001f, 1.5f, 255.99f, 300, inf_, -inf_, nan, 1.0f / 512, 1.0f / 1024, 255.998f});
  const auto k = inf::kitti_disparity_png(d);
  CHECK(k.shape() == Shape{1, 2, 6});
  // 1/512 · 256 = 0.5 rounds away from zero to 1; 1/1024 · 256 = 0.25 rounds to 0; 255.998·256 = 65535.49 -> 65535.
  CHECK(k.to_vector() == std::vector<float>{0, 0, 0, 384, 65533, 65535, 0, 0, 0, 1, 0, 65535});
  // Written with save_png16 and read back: the same integers.
  io::save_png16(tmp_path("k.png"), k);
  CHECK(io::load_image<float>(tmp_path("k.png")).to_vector() == k.to_vector());
  CHECK(inf::kitti_disparity_png(Tensor<float>::ones({1, 1, 1})).item() == 256);
  CHECK_GR_ERROR(inf::kitti_disparity_png(Tensor<float>::zeros({3, 1, 1})), "kitti_disparity_png", "[3,1,1]");
}

TEST_CASE("progress line: bar, counts, elapsed and ETA") {
  CHECK(gatedrccb_cli::format_duration(0.44) == "0.4 s");
  CHECK(gatedrccb_cli::format_duration(59.9) == "59.9 s");
  CHECK(gatedrccb_cli::format_duration(245) == "4 min 05 s");
  CHECK(gatedrccb_cli::format_duration(7380) == "2 h 03 min");
  CHECK(gatedrccb_cli::progress_line("infer", 0, 4, "pairs", 0.0, 8) == "infer [        ] 0/4 pairs, 0.0 s");
  CHECK(gatedrccb_cli::progress_line("infer", 1, 4, "pairs", 2.0, 8) ==
        "infer [##      ] 1/4 pairs, 2.0 s, ETA 6.0 s");
  CHECK(gatedrccb_cli::progress_line("simulate", 4, 4, "frames", 8.0, 8) == "simulate [########] 4/4 frames, 8.0 s");
}

TEST_CASE("viz: colorize_range, finite_range and the scale bar") {
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf_ = std::numeric_limits<float>::infinity();
  const auto d = Tensor<float>::from_vector({1, 1, 4}, {2, 10, nan, inf_});
  const auto r = gatedrccb::viz::finite_range(d);
  CHECK(r.lo == 2);
  CHECK(r.hi == 10);
  CHECK(r.finite == 2);
  CHECK(gatedrccb::viz::finite_range(Tensor<float>::full({1, 1, 1}, nan)).finite == 0);
  const auto c = gatedrccb::viz::colorize_range(d, 2, 10).to_vector();  // 3×1×4
  const auto t0 = gatedrccb::viz::turbo(0), t1 = gatedrccb::viz::turbo(1);
  for (int k = 0; k < 3; ++k) {
    CHECK(c[size_t(k * 4 + 0)] == float(t0[size_t(k)]));
    CHECK(c[size_t(k * 4 + 1)] == float(t1[size_t(k)]));
    CHECK(c[size_t(k * 4 + 2)] == 0);  // NaN: black
    CHECK(c[size_t(k * 4 + 3)] == 0);  // inf: black
  }
  // The bar: the picture unchanged on top, the strip below, the ramp from turbo(0) at x0 = 4 to turbo(1) at W-5.
  const int64_t H = 10, W = 200;
  const auto img = Tensor<float>::full({3, H, W}, 0.5f);
  const auto out = gatedrccb::viz::add_scale_bar(img, 0.0, 100.0);
  const int64_t HO = H + gatedrccb::viz::scale_bar_height(W);
  REQUIRE(out.shape() == Shape{3, HO, W});
  const auto v = out.to_vector();
  bool top_same = true;
  for (int k = 0; k < 3; ++k)
    for (int64_t i = 0; i < H * W; ++i) top_same = top_same && v[size_t(k * HO * W + i)] == 0.5f;
  CHECK(top_same);
  const int64_t ramp_y = H + 5;  // below the first ramp row, which the ticks start on
  for (int k = 0; k < 3; ++k) {
    CHECK(v[size_t((k * HO + ramp_y) * W + 5)] == float(gatedrccb::viz::turbo(1.0 / 191)[size_t(k)]));
    CHECK(v[size_t((k * HO + ramp_y) * W + 101)] == float(gatedrccb::viz::turbo(97.0 / 191)[size_t(k)]));
  }
  // Labels are drawn (some pure white pixels in the label rows beyond the tick columns) for a wide picture ...
  int64_t white = 0;
  for (int64_t y = H + 4 + 8 + 3; y < HO; ++y)
    for (int64_t x = 10; x < W - 10; ++x) white += v[size_t(y * W + x)] == 1.0f && v[size_t((2 * HO + y) * W + x)] == 1.0f;
  CHECK(white > 20);
  // ... and left out where they do not fit; the ramp is still drawn.
  const auto narrow = gatedrccb::viz::add_scale_bar(Tensor<float>::zeros({3, 2, 12}), 1000.0, 123456.0);
  CHECK(narrow.size(1) == 2 + gatedrccb::viz::scale_bar_height(12));
  CHECK_GR_ERROR(gatedrccb::viz::add_scale_bar(Tensor<float>::zeros({1, 2, 2}), 0, 1), "add_scale_bar", "[1,2,2]");
  CHECK_GR_ERROR(gatedrccb::viz::add_scale_bar(img, 0, 1, 1), "add_scale_bar", "ticks");
}
