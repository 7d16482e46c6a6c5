// data/sample.hpp, dataset.hpp, collate.hpp: a Dataset over a Gated2Depth fixture folder, the batch collate makes
// of its samples (stacked values, ids, undefined fields kept undefined), collate's errors, and sample_cast.
#include <doctest/doctest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <string>

#include <gatedrccb/data/collate.hpp>
#include <gatedrccb/data/dataset.hpp>
#include <gatedrccb/data/gated2depth.hpp>
#include <gatedrccb/data/sample.hpp>

#include "gradcheck.hpp"
#include "npz_writer.hpp"

namespace gr = gatedrccb;
namespace gd = gatedrccb::data;
using TF = gr::Tensor<float>;

namespace {
void mkdirs(const std::string& p) {
  for (size_t i = 1; i <= p.size(); ++i)
    if (i == p.size() || p[i] == '/') ::mkdir(p.substr(0, i).c_str(), 0755);
}
// A Gated2Depth folder with frames 00001 and 00002 (slice k of frame j: DN 100 k + 10 j + pixel index) and the
// split real_test_night listing both.
std::string g2d_fixture(int64_t h, int64_t w) {
  char tmpl[] = "/tmp/gatedrccb-sample-XXXXXX";
  REQUIRE(::mkdtemp(tmpl) != nullptr);
  const std::string root = tmpl;
  gd::Gated2DepthLayout l{root, true};
  for (int j = 1; j <= 2; ++j) {
    const std::string id = "0000" + std::to_string(j);
    for (int k = 0; k < 3; ++k) {
      mkdirs(root + "/data/real/gated" + std::to_string(k) + "_10bit");
      std::vector<float> v(size_t(h * w));
      for (size_t i = 0; i < v.size(); ++i) v[i] = float(100 * k + 10 * j + int(i));
      gr::io::save_png16(l.gated_path(k, id), TF::from_vector({1, h, w}, v));
    }
    mkdirs(root + "/data/real/depth_hdl64_gated_compressed");
    std::vector<float> d(size_t(h * w), 0.f);
    d[size_t(j)] = 10.f * float(j);
    npz_test::write(l.lidar_path(id), npz_test::zip({{"arr_0.npy", npz_test::npy_f32({h, w}, d)}}, true, true));
  }
  mkdirs(root + "/splits");
  std::FILE* f = std::fopen(l.split_path("real_test_night").c_str(), "wb");
  REQUIRE(f);
  std::fputs("00001\n00002\n", f);
  std::fclose(f);
  return root;
}
}  // namespace

TEST_CASE("Dataset over a Gated2Depth folder: size, get, indices out of range, samples in double") {
  const int64_t h = 3, w = 4;
  const std::string root = g2d_fixture(h, w);
  const gd::Gated2DepthDataset<float> ds(gd::Gated2DepthLayout{root, true}, "real_test_night");
  const gd::Dataset<float>& base = ds;  // used through the interface
  REQUIRE(base.size() == 2);
  const gd::Sample<float> s1 = base.get(1);
  CHECK(s1.ids == std::vector<std::string>{"00002"});
  CHECK(s1.night.item() == 1.f);
  CHECK_CLOSE(s1.gated_left.to_vector()[size_t(h * w + 3)], (100.0 + 20 + 3) / 1023, 1.2e-7);  // slice 1, pixel 3
  CHECK(s1.lidar_sparse.to_vector()[2] == 20.f);
  CHECK_GR_ERROR(base.get(2), "Dataset::get", "index 2", "2 samples");
  CHECK_GR_ERROR(base.get(-1), "Dataset::get", "index -1");
  // The same sample in double: every value converted once from the float decode, undefined fields stay so.
  const gd::Gated2DepthDataset<double> dd(gd::Gated2DepthLayout{root, true}, "real_test_night");
  const gd::Sample<double> s1d = dd.get(1);
  const auto gf = s1.gated_left.to_vector();
  const auto gdv = s1d.gated_left.to_vector();
  REQUIRE(gdv.size() == gf.size());
  for (size_t i = 0; i < gf.size(); ++i) CHECK(gdv[i] == double(gf[i]));
  CHECK_FALSE(s1d.rccb_left.defined());
  CHECK(s1d.ids == s1.ids);
  // A missing frame file is the reader's error, naming the file.
  ::unlink(gd::Gated2DepthLayout{root, true}.gated_path(2, "00001").c_str());
  CHECK_GR_ERROR(base.get(0), "gated2_10bit/00001.png");
}

TEST_CASE("collate: two samples stacked along a new first dimension, ids in order, undefined fields kept") {
  const int64_t h = 3, w = 4;
  const std::string root = g2d_fixture(h, w);
  const gd::Gated2DepthDataset<float> ds(gd::Gated2DepthLayout{root, true}, "real_test_night");
  const gd::Sample<float> a = ds.get(0), b = ds.get(1);
  const gd::Sample<float> batch = gd::collate<float>({a, b});
  CHECK(batch.ids == std::vector<std::string>{"00001", "00002"});
  CHECK(batch.gated_left.shape() == gr::Shape{2, 3, h, w});
  CHECK(batch.lidar_sparse.shape() == gr::Shape{2, 1, h, w});
  CHECK(batch.night.shape() == gr::Shape{2});  // scalars become a vector
  std::vector<float> expect = a.gated_left.to_vector();
  const auto bv = b.gated_left.to_vector();
  expect.insert(expect.end(), bv.begin(), bv.end());
  CHECK(batch.gated_left.to_vector() == expect);
  CHECK(batch.lidar_sparse.to_vector()[size_t(h * w + 2)] == 20.f);  // sample 1's LiDAR point
  CHECK_FALSE(batch.rccb_left.defined());
  CHECK_FALSE(batch.K_gated_left.defined());
  // Batches collate again (N stacked once more).
  CHECK(gd::collate<float>({batch}).gated_left.shape() == gr::Shape{1, 2, 3, h, w});
}

TEST_CASE("collate: shape mismatches and fields defined in only some samples are errors naming the field") {
  gd::Sample<float> a, b;
  a.ids = {"a"}, b.ids = {"b"};
  a.gated_left = TF::zeros({3, 2, 2});
  b.gated_left = TF::zeros({3, 2, 3});
  CHECK_GR_ERROR(gd::collate<float>({a, b}), "collate", "gated_left", "[3,2,3]", "[3,2,2]", "(b)");
  b.gated_left = TF::zeros({3, 2, 2});
  b.lidar_dense = TF::zeros({1, 2, 2});
  CHECK_GR_ERROR(gd::collate<float>({a, b}), "collate", "lidar_dense", "defined in sample 1 (b) but not in sample 0 (a)");
  a.lidar_dense = TF::zeros({1, 2, 2});
  a.night = TF::scalar(1.f);
  CHECK_GR_ERROR(gd::collate<float>({a, b}), "collate", "night", "defined in sample 0 (a) but not in sample 1 (b)");
  b.night = TF::scalar(0.f);
  CHECK(gd::collate<float>({a, b}).night.to_vector() == std::vector<float>{1.f, 0.f});
  CHECK_GR_ERROR(gd::collate<float>({}), "collate", "no samples");
}

TEST_CASE("Sample: every field is listed once by for_each_field") {
  // sample_cast and collate walk the fields through this list; a field missing from it would be dropped silently.
  gd::Sample<float> s;
  int n = 0;
  std::vector<std::string> names;
  gd::for_each_field<float>([&](const char* name, TF gd::Sample<float>::*m) {
    s.*m = TF::full({1}, float(n++));
    names.push_back(name);
  });
  CHECK(sizeof(gd::Sample<float>) == sizeof(std::vector<std::string>) + size_t(n) * sizeof(TF));
  for (size_t i = 0; i < names.size(); ++i)
    for (size_t j = i + 1; j < names.size(); ++j) CHECK(names[i] != names[j]);
  const gd::Sample<double> d = gd::sample_cast<double>(s);
  int k = 0;
  gd::for_each_field<double>([&](const char* name, gr::Tensor<double> gd::Sample<double>::*m) {
    CHECK_MESSAGE((d.*m).item() == double(k), name);
    ++k;
  });
}
