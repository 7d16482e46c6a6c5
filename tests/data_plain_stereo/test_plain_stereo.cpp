// Plain stereo data (data/plain_stereo.hpp): both layout forms (folder, list file), the file formats (8/16-bit,
// gray and RGB images; PFM with inf/NaN/negative values and bottom-to-top rows; KITTI PNG16 disparity), the
// validity mask, and every error: missing folders and files, ambiguous stems, bad list lines, size mismatches,
// truncated and corrupt files. Fixtures are written into a fresh temporary folder per test.
#include <doctest/doctest.h>

#ifdef GATEDRCCB_WITH_IO
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/data/plain_stereo.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace data = gatedrccb::data;
using TF = gr::Tensor<float>;

namespace {

std::string fresh_dir() {
  char tmpl[] = "/tmp/gatedrccb-plainstereo-XXXXXX";
  REQUIRE(::mkdtemp(tmpl) != nullptr);
  return tmpl;
}
void make_dir(const std::string& p) { REQUIRE(::mkdir(p.c_str(), 0755) == 0); }
void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), std::streamsize(bytes.size()));
  REQUIRE(f.good());
}
std::string read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}
// Keeps the first `keep` bytes of a file (a truncated download).
void truncate_to(const std::string& path, size_t keep) {
  const std::string b = read_bytes(path);
  REQUIRE(b.size() > keep);
  write_bytes(path, b.substr(0, keep));
}
std::string f32(float v) {
  std::string s(4, '\0');
  std::memcpy(s.data(), &v, 4);
  return s;
}
// A 3×h×w RGB image whose value at (k, y, x) is (1 + k + 3·(y·w + x)) (distinct values, all below 255).
TF rgb_pattern(int64_t h, int64_t w) {
  std::vector<float> v;
  for (int64_t k = 0; k < 3; ++k)
    for (int64_t i = 0; i < h * w; ++i) v.push_back(float(1 + k + 3 * i));
  return TF::from_vector({3, h, w}, v);
}

// A folder dataset of two 2×3 frames:
//   000001: gray 8-bit left, RGB 16-bit right, PFM disparity (bottom-to-top, with inf, NaN, -1 and 0)
//   000002: RGB 8-bit left and right, KITTI PNG16 disparity (0 = invalid)
std::string make_folder(bool with_disp = true) {
  const std::string d = fresh_dir();
  for (const char* s : {"left", "right"}) make_dir(d + "/" + s);
  gr::io::save_png8(d + "/left/000001.png", TF::from_vector({1, 2, 3}, {0, 51, 102, 153, 204, 255}));
  gr::io::save_png16(d + "/right/000001.png", TF::full({3, 2, 3}, 65535));
  gr::io::save_png8(d + "/left/000002.png", rgb_pattern(2, 3));
  gr::io::save_png8(d + "/right/000002.png", rgb_pattern(2, 3));
  write_bytes(d + "/left/.hidden.png", "not an image: hidden files are ignored");
  write_bytes(d + "/left/notes.txt", "other extensions are ignored");
  if (with_disp) {
    make_dir(d + "/disp");
    // Written by hand: PFM rows are stored bottom to top, so the file's first row is the image's row 1.
    const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
    std::string pfm = "Pf\n3 2\n-1.0\n";
    for (float v : {4.5f, -1.f, 0.f}) pfm += f32(v);  // image row 1
    for (float v : {1.f, inf, nan}) pfm += f32(v);    // image row 0
    write_bytes(d + "/disp/000001.pfm", pfm);
    gr::io::save_png16(d + "/disp/000002.png", TF::from_vector({1, 2, 3}, {0, 256, 384, 65535, 1, 0}));
  }
  return d;
}

}  // namespace

TEST_CASE("plain stereo folder: sorted by id, images in [0, 1] as 3×H×W, PFM and PNG16 disparity with validity") {
  const std::string d = make_folder();
  CHECK(data::is_plain_stereo(d));
  const auto es = data::list_plain_stereo(d);
  REQUIRE(es.size() == 2);
  CHECK(es[0].id == "000001");
  CHECK(es[1].id == "000002");
  CHECK(es[0].left == d + "/left/000001.png");
  CHECK(es[0].right == d + "/right/000001.png");
  CHECK(es[0].disparity == d + "/disp/000001.pfm");
  CHECK(es[1].disparity == d + "/disp/000002.png");

  const data::Sample<float> a = data::read_plain_stereo(es[0]);
  CHECK(a.ids == std::vector<std::string>{"000001"});
  REQUIRE(a.image_left.shape() == gr::Shape{3, 2, 3});
  // Gray replicated into R, G, B, divided by 255.
  const std::vector<float> gray = {0, 0.2f, 0.4f, 0.6f, 0.8f, 1};
  const std::vector<float> l = a.image_left.to_vector();
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < 6; ++i) CHECK(l[size_t(k * 6 + i)] == doctest::Approx(gray[size_t(i)]).epsilon(1e-6));
  // 16-bit: divided by 65535.
  REQUIRE(a.image_right.shape() == gr::Shape{3, 2, 3});
  CHECK(a.image_right.to_vector() == std::vector<float>(18, 1.f));
  // Row 0 is the image's top row (the file's last); inf, NaN, -1 and 0 are invalid and stored as 0.
  REQUIRE(a.disparity_left.shape() == gr::Shape{1, 2, 3});
  CHECK(a.disparity_left.to_vector() == std::vector<float>{1, 0, 0, 4.5f, 0, 0});
  CHECK(a.disparity_valid.to_vector() == std::vector<float>{1, 0, 0, 1, 0, 0});
  CHECK_FALSE(a.disparity_right.defined());

  const data::Sample<float> b = data::read_plain_stereo(es[1]);
  const std::vector<float> bl = b.image_left.to_vector();
  CHECK(bl[0] == doctest::Approx(1.f / 255));   // R of (0, 0)
  CHECK(bl[6] == doctest::Approx(2.f / 255));   // G of (0, 0)
  CHECK(bl[17] == doctest::Approx(18.f / 255)); // B of (1, 2)
  CHECK(b.disparity_left.to_vector() == std::vector<float>{0, 1, 1.5f, 65535.f / 256, 1.f / 256, 0});
  CHECK(b.disparity_valid.to_vector() == std::vector<float>{0, 1, 1, 1, 1, 0});

  // The Dataset wrapper reads the same frames.
  data::PlainStereoDataset<double> ds(d);
  CHECK(ds.size() == 2);
  const data::Sample<double> bd = ds.get(1);
  CHECK(bd.ids == std::vector<std::string>{"000002"});
  CHECK(bd.disparity_left.to_vector()[2] == 1.5);
  CHECK_GR_ERROR(ds.get(2), "Dataset::get:");
}

TEST_CASE("plain stereo folder without disp/: test data, no disparity fields") {
  const std::string d = make_folder(false);
  const auto es = data::list_plain_stereo(d);
  REQUIRE(es.size() == 2);
  CHECK(es[0].disparity.empty());
  const data::Sample<float> s = data::read_plain_stereo(es[1]);
  CHECK(s.image_left.defined());
  CHECK(s.image_right.defined());
  CHECK_FALSE(s.disparity_left.defined());
  CHECK_FALSE(s.disparity_valid.defined());
}

TEST_CASE("plain stereo list: file order, comments, blank lines, CR LF, tabs, relative and absolute paths") {
  const std::string d = make_folder();
  const std::string list = d + "/pairs.txt";
  write_bytes(list, "# left right disparity\n"
                    "\n"
                    "left/000002.png right/000002.png   disp/000002.png\r\n"
                    "   \t\n"
                    "  # an indented comment\n"
                    "\tleft/000001.png\t" + d + "/right/000001.png\n"
                    "left/000001.png right/000001.png");
  CHECK(data::is_plain_stereo(list));
  const auto es = data::list_plain_stereo(list);
  REQUIRE(es.size() == 3);
  CHECK(es[0].id == "000002");
  CHECK(es[0].left == d + "/left/000002.png");
  CHECK(es[0].disparity == d + "/disp/000002.png");
  CHECK(es[1].id == "000001");
  CHECK(es[1].right == d + "/right/000001.png");  // absolute: kept
  CHECK(es[1].disparity.empty());                 // two columns: no ground truth
  CHECK(es[2].id == "000001");                    // a repeated id is allowed in a list
  const data::Sample<float> s = data::read_plain_stereo(es[0]);
  CHECK(s.disparity_left.to_vector()[2] == 1.5f);
  CHECK_FALSE(data::read_plain_stereo(es[1]).disparity_left.defined());
}

TEST_CASE("is_plain_stereo: a .txt list or a folder with left/ and right/, nothing else") {
  const std::string d = fresh_dir();
  CHECK_FALSE(data::is_plain_stereo(d));
  CHECK_FALSE(data::is_plain_stereo(d + "/missing"));
  make_dir(d + "/left");
  CHECK_FALSE(data::is_plain_stereo(d));
  make_dir(d + "/right");
  CHECK(data::is_plain_stereo(d));
  write_bytes(d + "/a.json", "{}");
  CHECK_FALSE(data::is_plain_stereo(d + "/a.json"));
  write_bytes(d + "/a.TXT", "");
  CHECK(data::is_plain_stereo(d + "/a.TXT"));
}

TEST_CASE("list_plain_stereo errors name the folder, the stem or the list line") {
  const std::string d = fresh_dir();
  CHECK_GR_ERROR(data::list_plain_stereo(d + "/missing"), "list_plain_stereo:", "missing", "no such");
  CHECK_GR_ERROR(data::list_plain_stereo(d), "list_plain_stereo:", "neither", d + "/left");
  make_dir(d + "/left");
  CHECK_GR_ERROR(data::list_plain_stereo(d), "list_plain_stereo:", "no right/", d + "/right");
  make_dir(d + "/right");
  CHECK_GR_ERROR(data::list_plain_stereo(d), "list_plain_stereo:", "no images", d + "/left");

  gr::io::save_png8(d + "/left/000001.png", rgb_pattern(2, 3));
  gr::io::save_png8(d + "/right/000001.png", rgb_pattern(2, 3));
  gr::io::save_png8(d + "/left/000003.png", rgb_pattern(2, 3));
  CHECK_GR_ERROR(data::list_plain_stereo(d), "list_plain_stereo:", "frame '000003'", "no right image", d + "/right");
  gr::io::save_png8(d + "/right/000003.jpg", rgb_pattern(2, 3));  // PNG bytes: only the name matters here
  CHECK(data::list_plain_stereo(d).size() == 2);
  gr::io::save_png8(d + "/right/000003.png", rgb_pattern(2, 3));
  CHECK_GR_ERROR(data::list_plain_stereo(d), "list_plain_stereo:", "two files", "000003.jpg", "000003.png");
  REQUIRE(std::remove((d + "/right/000003.jpg").c_str()) == 0);

  make_dir(d + "/disp");
  gr::io::save_pfm(d + "/disp/000001.pfm", TF::ones({1, 2, 3}));
  CHECK_GR_ERROR(data::list_plain_stereo(d), "list_plain_stereo:", "frame '000003'", "no disparity", d + "/disp");

  // List files.
  write_bytes(d + "/bad.txt", "left/000001.png right/000001.png\n\nleft/000001.png\n");
  CHECK_GR_ERROR(data::list_plain_stereo(d + "/bad.txt"), "list_plain_stereo:", "bad.txt:3", "1 field");
  write_bytes(d + "/four.txt", "a b c d\n");
  CHECK_GR_ERROR(data::list_plain_stereo(d + "/four.txt"), "list_plain_stereo:", "four.txt:1", "4 fields");
  write_bytes(d + "/gone.txt", "# header\nleft/000001.png right/000009.png\n");
  CHECK_GR_ERROR(data::list_plain_stereo(d + "/gone.txt"), "list_plain_stereo:", "gone.txt:2", "right image",
                 d + "/right/000009.png", "does not exist");
  write_bytes(d + "/nodisp.txt", "left/000001.png right/000001.png disp/000009.pfm\n");
  CHECK_GR_ERROR(data::list_plain_stereo(d + "/nodisp.txt"), "list_plain_stereo:", "disparity", "000009.pfm");
  write_bytes(d + "/empty.txt", "# nothing\n\n");
  CHECK_GR_ERROR(data::list_plain_stereo(d + "/empty.txt"), "list_plain_stereo:", "empty.txt", "no frames");
}

TEST_CASE("read_plain_stereo errors: sizes, disparity formats, truncated and corrupt files name the frame and file") {
  const std::string d = make_folder();
  const std::string L = d + "/left/000002.png", R = d + "/right/000002.png";
  auto entry = [&](const std::string& left, const std::string& right, const std::string& disp) {
    return data::PlainStereoEntry{"f", left, right, disp};
  };
  // Right image of another size.
  gr::io::save_png8(d + "/wide.png", rgb_pattern(2, 4));
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, d + "/wide.png", "")), "read_plain_stereo:", "frame 'f'",
                 "wide.png", "[3,2,4]", "000002.png", "[3,2,3]");
  // Disparity of another size than the left image.
  gr::io::save_pfm(d + "/small.pfm", TF::ones({1, 3, 3}));
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, R, d + "/small.pfm")), "read_plain_stereo:", "small.pfm",
                 "[1,3,3]", "000002.png", "[3,2,3]");
  // Disparity formats.
  gr::io::save_pfm(d + "/rgb.pfm", TF::ones({3, 2, 3}));
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, R, d + "/rgb.pfm")), "read_plain_stereo:", "load_disparity:",
                 "rgb.pfm", "one-channel");
  gr::io::save_png8(d + "/d8.png", TF::ones({1, 2, 3}));
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, R, d + "/d8.png")), "load_disparity:", "d8.png", "16-bit");
  gr::io::save_png16(d + "/d3.png", TF::ones({3, 2, 3}));
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, R, d + "/d3.png")), "load_disparity:", "d3.png", "one channel");
  write_bytes(d + "/d.npy", "x");
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, R, d + "/d.npy")), "load_disparity:", "d.npy", "unknown");
  // Truncated PFM (half its data) and truncated PNG.
  gr::io::save_pfm(d + "/cut.pfm", TF::ones({1, 2, 3}));
  truncate_to(d + "/cut.pfm", 20);
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, R, d + "/cut.pfm")), "read_plain_stereo:", "frame 'f'",
                 "load_pfm:", "cut.pfm");
  gr::io::save_png8(d + "/cut.png", rgb_pattern(16, 16));
  truncate_to(d + "/cut.png", read_bytes(d + "/cut.png").size() / 2);
  CHECK_GR_ERROR(data::read_plain_stereo(entry(d + "/cut.png", R, "")), "read_plain_stereo:", "frame 'f'", "cut.png");
  CHECK_GR_ERROR(data::read_plain_stereo(entry(L, d + "/cut.png", "")), "read_plain_stereo:", "cut.png");
  // Not an image at all, and a missing file.
  write_bytes(d + "/junk.png", "this is not a PNG file");
  CHECK_GR_ERROR(data::read_plain_stereo(entry(d + "/junk.png", R, "")), "read_plain_stereo:", "junk.png");
  CHECK_GR_ERROR(data::read_plain_stereo(entry(d + "/none.png", R, "")), "read_plain_stereo:", "none.png",
                 "cannot open");
  CHECK_GR_ERROR(data::read_plain_stereo(entry("", R, "")), "read_plain_stereo:", "no left image");
  // An empty right path leaves image_right undefined (the Sample's right image is optional).
  CHECK_FALSE(data::read_plain_stereo(entry(L, "", "")).image_right.defined());
}
#endif
