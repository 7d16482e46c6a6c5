// .npz, Gated2Depth and Gated Stereo readers on small files the test writes in those formats: round trips,
// normalisation, split parsing, and corrupt or inconsistent files that must throw naming the file.
#include <doctest/doctest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <string>

#include <gatedrccb/data/gated2depth.hpp>
#include <gatedrccb/data/gated_stereo.hpp>
#include <gatedrccb/io/npz.hpp>

#include "gradcheck.hpp"
#include "npz_writer.hpp"

namespace gr = gatedrccb;
namespace gd = gatedrccb::data;
using TF = gr::Tensor<float>;

namespace {
std::string temp_dir() {
  char tmpl[] = "/tmp/gatedrccb-readers-XXXXXX";
  REQUIRE(::mkdtemp(tmpl) != nullptr);
  return tmpl;
}
void mkdirs(const std::string& p) {
  for (size_t i = 1; i <= p.size(); ++i)
    if (i == p.size() || p[i] == '/') ::mkdir(p.substr(0, i).c_str(), 0755);
}
void write_text(const std::string& path, const std::string& s) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  std::fwrite(s.data(), 1, s.size(), f);
  std::fclose(f);
}
std::vector<float> ramp(int64_t n, float a, float step) {
  std::vector<float> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) v[size_t(i)] = a + step * float(i);
  return v;
}
void write_depth_npz(const std::string& path, int64_t h, int64_t w, const std::vector<float>& v, bool deflate = true) {
  npz_test::write(path, npz_test::zip({{"arr_0.npy", npz_test::npy_f32({h, w}, v)}}, deflate, true));
}
}  // namespace

TEST_CASE("npz: stored, deflated and ZIP64-local-header archives round trip") {
  const std::string d = temp_dir();
  const auto v = ramp(6, -1.5f, 0.25f);
  const auto w = ramp(3, 10.f, 1.f);
  for (bool deflate : {false, true})
    for (bool z64 : {false, true}) {
      CAPTURE(deflate);
      CAPTURE(z64);
      const std::string p = d + "/a.npz";
      npz_test::write(p, npz_test::zip({{"arr_0.npy", npz_test::npy_f32({2, 3}, v)},
                                        {"extra.npy", npz_test::npy_f32({3}, w)}},
                                       deflate, z64));
      TF a = gr::io::load_npz<float>(p);
      CHECK(a.shape() == gr::Shape{2, 3});
      CHECK(a.to_vector() == v);
      CHECK(gr::io::load_npz<double>(p, "extra").to_vector() == std::vector<double>{10, 11, 12});
      CHECK(gr::io::npz_keys(p) == std::vector<std::string>{"arr_0", "extra"});
    }
}

TEST_CASE("npz: corrupt files throw naming the file") {
  const std::string d = temp_dir();
  const std::string p = d + "/c.npz";
  const auto good = npz_test::zip({{"arr_0.npy", npz_test::npy_f32({2, 2}, {1, 2, 3, 4})}}, false, false);
  npz_test::write(p, good);
  CHECK_GR_ERROR(gr::io::load_npz<float>(p, "nope"), "load_npz:", p.c_str(), "no array 'nope'");
  {
    auto b = good;
    b[b.size() / 3] ^= 0x40;  // a byte of the stored member's data: CRC mismatch (or a broken header)
    npz_test::write(p, b);
    CHECK_GR_ERROR(gr::io::load_npz<float>(p), "load_npz:", p.c_str());
  }
  {
    auto b = good;
    b.resize(b.size() - 30);  // truncated: the end record is gone
    npz_test::write(p, b);
    CHECK_GR_ERROR(gr::io::load_npz<float>(p), "load_npz:", p.c_str(), "end-of-central-directory");
  }
  {
    npz_test::write(p, npz_test::Bytes(100, 7));
    CHECK_GR_ERROR(gr::io::load_npz<float>(p), "load_npz:", p.c_str());
  }
  {
    // the member says 2×3 but holds four values
    auto npy = npz_test::npy_f32({2, 3}, {1, 2, 3, 4});
    npz_test::write(p, npz_test::zip({{"arr_0.npy", npy}}, true, false));
    CHECK_GR_ERROR(gr::io::load_npz<float>(p), "load_npz:", p.c_str(), "[2,3]");
  }
  {
    // the central directory's compression method (the reader trusts only the directory, as np.savez requires)
    auto b = good;
    const size_t cd = b.size() - 22 - (46 + 9);  // one entry named "arr_0.npy" before the 22-byte end record
    b[cd + 10] = 12;
    npz_test::write(p, b);
    CHECK_GR_ERROR(gr::io::load_npz<float>(p), "load_npz:", p.c_str(), "compression method 12");
  }
  {
    // a deflated member that claims far more bytes than deflate can produce (found by fuzz_npz): refused before
    // any allocation
    auto b = npz_test::zip({{"arr_0.npy", npz_test::npy_f32({2, 2}, {1, 2, 3, 4})}}, true, false);
    const size_t cd = b.size() - 22 - (46 + 9);
    b[cd + 24] = 0xFF, b[cd + 25] = 0xFF, b[cd + 26] = 0xFF, b[cd + 27] = 0x3F;
    npz_test::write(p, b);
    CHECK_GR_ERROR(gr::io::load_npz<float>(p), "load_npz:", p.c_str(), "1032:1");
  }
  CHECK_GR_ERROR(gr::io::load_npz<float>(d + "/missing.npz"), "load_npz:", "missing.npz");
}

TEST_CASE("Gated2Depth layout: split, normalised slices, LiDAR depth, and errors naming the file") {
  const std::string root = temp_dir();
  gd::Gated2DepthLayout l{root, true};
  const int64_t h = 4, w = 6;
  for (int k = 0; k < 3; ++k) {
    mkdirs(root + "/data/real/gated" + std::to_string(k) + "_10bit");
    std::vector<float> v = ramp(h * w, float(100 * k), 40.f);
    v[0] = 1100;  // above 10 bits: clipped to 1023
    gr::io::save_png16(l.gated_path(k, "00001"), TF::from_vector({1, h, w}, v));
  }
  mkdirs(root + "/data/real/depth_hdl64_gated_compressed");
  std::vector<float> depth(size_t(h * w), 0.f);
  depth[7] = 12.5f;
  depth[20] = 95.25f;
  write_depth_npz(l.lidar_path("00001"), h, w, depth);
  mkdirs(root + "/splits");
  write_text(l.split_path("real_test_night"), "00001\r\n\n");
  write_text(l.split_path("real_test_day"), "00001\n0000x\n");

  const auto s = gd::read_gated2depth_split(l, "real_test_night");
  REQUIRE(s.size() == 1);
  CHECK(s[0].id == "00001");
  CHECK(s[0].night);
  CHECK_GR_ERROR(gd::read_gated2depth_split(l, "real_test_day"), "read_gated2depth_split", "real_test_day.txt",
                 "0000x");

  const gd::Sample<float> f = gd::read_gated2depth_frame(l, s[0]);
  CHECK(f.ids == std::vector<std::string>{"00001"});
  CHECK(f.gated_left.shape() == gr::Shape{3, h, w});
  CHECK(f.lidar_sparse.shape() == gr::Shape{1, h, w});
  CHECK(f.night.item() == 1.f);
  // What Gated2Depth does not have stays undefined (the right camera, passive captures, RCCB, calibration).
  for (const gr::Tensor<float>* t : {&f.gated_right, &f.passive_left, &f.ambient_left, &f.rccb_left, &f.K_gated_left,
                                     &f.T_gl_cl, &f.depth_left, &f.lidar_dense})
    CHECK_FALSE(t->defined());
  CHECK_FALSE(gd::read_gated2depth_frame(l, "00001").night.defined());  // no split: day or night unknown
  const auto g = f.gated_left.to_vector();
  // Float results of one division (or a double formula rounded to float once): rtol 1.2e-7 = 2⁻²³.
  CHECK_CLOSE(g[0], 1.0, 0);                   // 1100 clipped to 1023
  CHECK_CLOSE(g[1], 40.0 / 1023, 1.2e-7);            // slice 0, pixel 1
  CHECK_CLOSE(g[size_t(h * w + 2)], 180.0 / 1023, 1.2e-7);  // slice 1, pixel 2: 100 + 2·40
  CHECK(f.lidar_sparse.to_vector()[7] == 12.5f);
  CHECK(f.lidar_sparse.to_vector()[20] == 95.25f);
  const auto valid = f.lidar_sparse_valid.to_vector();
  for (size_t i = 0; i < valid.size(); ++i) CHECK(valid[i] == (i == 7 || i == 20 ? 1.f : 0.f));

  // a depth map of another size
  write_depth_npz(l.lidar_path("00001"), h, w - 1, std::vector<float>(size_t(h * (w - 1)), 1.f));
  CHECK_GR_ERROR(gd::read_gated2depth_frame(l, "00001"), "read_gated2depth_frame", "00001.npz", "[1,4,5]");
  // NaN depth
  std::vector<float> bad = depth;
  bad[3] = std::nanf("");
  write_depth_npz(l.lidar_path("00001"), h, w, bad);
  CHECK_GR_ERROR(gd::read_gated2depth_frame(l, "00001"), "read_gated2depth_frame", "00001.npz", "element 3");
  // an 8-bit slice
  write_depth_npz(l.lidar_path("00001"), h, w, depth);
  gr::io::save_png8(l.gated_path(2, "00001"), TF::zeros({1, h, w}));
  CHECK_GR_ERROR(gd::read_gated2depth_frame(l, "00001"), "read_gated2depth_frame", "gated2_10bit/00001.png", "16-bit");
  // a slice of another size
  gr::io::save_png16(l.gated_path(2, "00001"), TF::zeros({1, h + 1, w}));
  CHECK_GR_ERROR(gd::read_gated2depth_frame(l, "00001"), "read_gated2depth_frame", "gated2_10bit/00001.png", "[1,5,6]");
  // a missing slice
  CHECK_GR_ERROR(gd::read_gated2depth_frame(l, "00002"), "00002.png");
}

TEST_CASE("Gated Stereo layout: split lines, type8-10 slices, passive normalisation by daytime, LiDAR") {
  const std::string root = temp_dir();
  gd::GatedStereoLayout l{root};
  const std::string rec = "2022-10-11_18-54-41";
  const int64_t h = 3, w = 5;
  for (const char* side : {"left", "right"})
    for (int type : {6, 7, 8, 9, 10}) {
      const std::string dir = l.gated_dir(rec, side, type);
      mkdirs(dir);
      std::vector<float> v = ramp(h * w, float(10 * type), 50.f);
      gr::io::save_tiff16(dir + "/00042_1665507281123.tiff", TF::from_vector({1, h, w}, v));
      gr::io::save_tiff16(dir + "/000420_1665507299.tiff", TF::zeros({1, h, w}));  // index 420 must not match 00042
    }
  mkdirs(l.lidar_dir(rec));
  std::vector<float> depth(size_t(h * w), 0.f);
  depth[4] = 150.5f;
  write_depth_npz(l.lidar_dir(rec) + "/00042_1665507281123.npz", h, w, depth);
  mkdirs(root + "/splits");
  write_text(l.split_path("test_night"), rec + ",00042\n");
  write_text(l.split_path("test_day"), rec + ",00042\n");
  write_text(l.split_path("broken"), rec + " 00042\n");

  const auto night = gd::read_gated_stereo_split(l, "test_night");
  REQUIRE(night.size() == 1);
  CHECK(night[0].recording == rec);
  CHECK(night[0].idx == "00042");
  CHECK(night[0].night);
  CHECK(night[0].id() == rec + "_00042");
  CHECK_GR_ERROR(gd::read_gated_stereo_split(l, "broken"), "read_gated_stereo_split", "broken.txt", "<recording>,<index>");

  const gd::Sample<float> fn = gd::read_gated_stereo_frame(l, night[0]);
  CHECK(fn.ids == std::vector<std::string>{rec + "_00042"});
  CHECK(fn.night.item() == 1.f);
  CHECK(fn.gated_left.shape() == gr::Shape{3, h, w});
  CHECK(fn.gated_right.shape() == gr::Shape{3, h, w});
  CHECK_CLOSE(fn.gated_left.to_vector()[1], (80.0 + 50) / 1023, 1.2e-7);  // type8, pixel 1
  CHECK_CLOSE(fn.gated_right.to_vector()[size_t(2 * h * w)], 100.0 / 1023, 1.2e-7);  // type10, pixel 0
  // The passive captures, one convention for every layout: channel 0 the short (type7), 1 the long (type6)
  // exposure, normalised as the slices.
  CHECK(fn.passive_left.shape() == gr::Shape{2, h, w});
  CHECK_CLOSE(fn.passive_left.to_vector()[1], (70.0 + 50) / 1023, 1.2e-7);              // type7, pixel 1
  CHECK_CLOSE(fn.passive_right.to_vector()[size_t(h * w + 2)], 160.0 / 1023, 1.2e-7);  // type6, pixel 2
  // The loader's passive target, night: type6, (DN - 87)/1023 · 0.40178904, clipped at 0 for DN = 60 and 110 (< 87)
  CHECK(fn.ambient_left.shape() == gr::Shape{1, h, w});
  CHECK_CLOSE(fn.ambient_left.to_vector()[0], 0.0, 0);
  CHECK_CLOSE(fn.ambient_left.to_vector()[2], (160.0 - 87) / 1023 * 0.40178904, 1.2e-7);
  CHECK(fn.lidar_sparse.to_vector()[4] == 150.5f);
  CHECK(fn.lidar_sparse_valid.to_vector()[4] == 1.f);
  CHECK(fn.lidar_sparse_valid.to_vector()[3] == 0.f);
  CHECK_FALSE(fn.rccb_left.defined());
  CHECK_FALSE(fn.K_gated_left.defined());

  const auto day = gd::read_gated_stereo_split(l, "test_day");
  const gd::Sample<float> fd = gd::read_gated_stereo_frame(l, day[0]);
  CHECK(fd.night.item() == 0.f);
  // day: type7 (70 + 50 i), factor 1.49722222
  CHECK_CLOSE(fd.ambient_right.to_vector()[3], (220.0 - 87) / 1023 * 1.49722222, 1.2e-7);
  CHECK(fd.passive_right.to_vector() == fn.passive_right.to_vector());  // the captures do not depend on daytime

  // the recording info overrides the split name's daytime
  write_text(root + "/recording_info_gatedstereo.json", "{\"" + rec + "\": {\"daytime\": \"day\"}}");
  CHECK_FALSE(gd::read_gated_stereo_split(l, "test_night")[0].night);
  write_text(root + "/recording_info_gatedstereo.json", "{\"" + rec + "\": {\"daytime\": 3}}");
  CHECK_GR_ERROR(gd::read_gated_stereo_split(l, "test_night"), "recording_info_gatedstereo.json", "daytime");
  ::unlink((root + "/recording_info_gatedstereo.json").c_str());

  // two files for one index, a missing LiDAR file, and a LiDAR map of another size
  const std::string dup = l.gated_dir(rec, "right", 9) + "/00042_999.tiff";
  gr::io::save_tiff16(dup, TF::zeros({1, h, w}));
  CHECK_GR_ERROR(gd::read_gated_stereo_frame(l, night[0]), "read_gated_stereo_frame", "type9", "2 files match 00042");
  ::unlink(dup.c_str());
  const std::string lp = l.lidar_dir(rec) + "/00042_1665507281123.npz";
  write_depth_npz(lp, h, w + 1, std::vector<float>(size_t(h * (w + 1)), 0.f));
  CHECK_GR_ERROR(gd::read_gated_stereo_frame(l, night[0]), "read_gated_stereo_frame", "00042_1665507281123.npz", "[1,3,6]");
  ::unlink(lp.c_str());
  CHECK_GR_ERROR(gd::read_gated_stereo_frame(l, night[0]), "lidar_vls128_projected", "no file 00042*.npz");
}
