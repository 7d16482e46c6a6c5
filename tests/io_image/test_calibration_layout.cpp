// io/calibration.hpp and data/own_layout.hpp: JSON round trips and malformed files; a simulated frame written and
// read back; splits; resumability markers; corrupt files in the layout.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>

#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/data/own_layout_writer.hpp>
#include <gatedrccb/io/calibration.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/io/safetensors.hpp>

#include "gradcheck.hpp"

using namespace gatedrccb;

namespace {
void write_text(const std::string& p, const std::string& s) {
  std::FILE* f = std::fopen(p.c_str(), "wb");
  REQUIRE(f);
  std::fwrite(s.data(), 1, s.size(), f);
  std::fclose(f);
}
}  // namespace

TEST_CASE("calibration JSON round trip: CameraInfo, extrinsics (quaternions normalised), gating") {
  io::Calibration c;
  c.cameras["gated_left"] = io::CameraInfo::pinhole("bwv_cam_optical_left", 1280, 720, 2401.082713, 2401.082713,
                                                     703.048393, 263.593332);
  c.cameras["gated_right"] = io::CameraInfo::pinhole("bwv_cam_optical_right", 1280, 720, 2401.082713, 2401.082713,
                                                      703.048393, 263.593332, 0.7635);
  c.cameras["gated_left"].D = {0.299878, -0.841031, -0.001465, 0.004877, 0};
  c.extrinsics.push_back({"a", "b", {1, 2, 3}, {0, 0, 0, 2}});
  c.extra["gating"] = data::gating_to_json(imaging::GatingConfig::defaults());
  const std::string p = "/tmp/gatedrccb_test_calib.json";
  io::save_calibration(p, c);
  const io::Calibration r = io::load_calibration(p);
  REQUIRE(r.cameras.size() == 2);
  // JSON keeps every double exactly (nlohmann writes the shortest round-trip form): rtol 0 where a value only
  // went through the file.
  CHECK_CLOSE(r.cameras.at("gated_right").P[3], -2401.082713 * 0.7635, 0);
  CHECK_CLOSE(r.cameras.at("gated_left").D[1], -0.841031, 0);
  CHECK(r.cameras.at("gated_left").frame_id == "bwv_cam_optical_left");
  CHECK_CLOSE(r.extrinsics[0].q[3], 1.0, 1e-15);
  CHECK(r.extrinsics[0].t[2] == 3.0);
  const auto g = data::gating_from_json(r.extra["gating"], p);
  CHECK_CLOSE(g.slices[1].delay_m, imaging::GatingConfig::defaults().slices[1].delay_m, 0);
  CHECK_CLOSE(g.dark[1], 70.0 / 1023, 0);
  // A lone ROS CameraInfo file (Gated Stereo layout).
  io::save_camera_info(p, c.cameras["gated_left"]);
  CHECK_CLOSE(io::load_camera_info(p).K[2], 703.048393, 0);
}

TEST_CASE("malformed calibration files throw naming the file and the field") {
  const std::string p = "/tmp/gatedrccb_test_badcalib.json";
  write_text(p, "{\"cameras\": {\"x\": {\"width\": 10, \"height\": 5, \"K\": [1,2,3]}}}");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "cameras.x.K");
  write_text(p, "{\"cameras\": ");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "not valid JSON");
  write_text(p, "[1, 2]");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "gatedrccb_test_badcalib.json");
  write_text(p, "{\"cameras\": {\"x\": {\"width\": -3, \"height\": 5}}}");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "bad image size");
  nlohmann::json j = data::gating_to_json(imaging::GatingConfig::defaults());
  j["slices"][2]["gate_m"] = -1.0;
  CHECK_GR_ERROR(data::gating_from_json(j, "g.json"), "load_calibration:", "slice 2");
  CHECK_GR_ERROR(io::load_calibration("/tmp/gatedrccb_no_such_calib.json"), "load_calibration:", "no_such");
}

TEST_CASE("own layout: a simulated frame round-trips through the files") {
  imaging::SimConfig cfg;
  cfg.scale = 0.05;
  cfg.lidar_scans = 3;
  const std::string root = "/tmp/gatedrccb_test_layout";
  data::prepare_root(root, false);
  const auto f = imaging::simulate_frame(9, 3, cfg);
  const std::string id = data::frame_id(3);
  CHECK(id == "000003");
  CHECK_FALSE(data::frame_complete(root + "_nothing", id, false));
  data::write_frame(root, id, f);
  CHECK(data::frame_complete(root, id, false));
  CHECK_FALSE(data::frame_complete(root, id, true));  // no raw mosaics were written
  // Resumability: a frame missing any one of its files is incomplete (and would be rendered again).
  for (const std::string& rel : data::OwnLayout::frame_files(id, false)) {
    const std::string p = root + "/" + rel, keep = p + ".keep";
    REQUIRE(std::rename(p.c_str(), keep.c_str()) == 0);
    CHECK_FALSE(data::frame_complete(root, id, false));
    REQUIRE(std::rename(keep.c_str(), p.c_str()) == 0);
  }
  CHECK(data::OwnLayout::frame_files(id, false).size() == 22);  // 2 × (3 + 2 + 1 + 2) + 2 + 2 + 1 + 1
  data::write_splits(root, {{3, false}, {8, true}, {9, false}});
  io::save_calibration(root + "/calib.json", data::rig_calibration(imaging::Rig::make(cfg.scale), cfg));

  const data::OwnFrame r = data::read_frame(root, id);
  CHECK_FALSE(r.night);
  CHECK_CLOSE(r.meta["ego_speed_mps"].get<double>(), f.speed, 0);
  const auto g = f.gated_left.to_vector(), rg = r.gated_left.to_vector();
  REQUIRE(g.size() == rg.size());
  // Integer DN through a 16-bit PNG, then divided by 1023 once in double and once in float: within a float rounding.
  for (size_t i = 0; i < g.size(); ++i) CHECK_CLOSE(rg[i], g[i] / 1023.0f, 1.2e-7);
  CHECK(r.depth_left.to_vector() == f.depth_left.to_vector());
  CHECK(r.lidar_sparse.to_vector() == f.lidar_sparse.to_vector());
  CHECK(r.semantic_left.to_vector() == f.semantic_left.to_vector());
  // The PNG depth is metres×256.
  const auto png = io::load_image<float>(root + "/depth_gated_left/" + id + ".png").to_vector();
  const auto d = f.depth_left.to_vector();
  for (size_t i = 0; i < d.size(); i += 7)
    if (d[i] > 0 && d[i] < 255) CHECK(std::abs(png[i] / 256.0 - d[i]) <= 1.0 / 512 + 1e-6);

  const auto all = data::read_split(root, "all");
  REQUIRE(all.size() == 3);
  CHECK(all[1].id == "000008");
  CHECK(all[1].night);
  const auto test_day = data::read_split(root, "test_day");
  REQUIRE(test_day.size() == 1);
  CHECK(test_day[0].id == "000009");
  CHECK(data::read_split(root, "val_night").size() == 1);
  const io::Calibration c = io::load_calibration(root + "/calib.json");
  CHECK(c.cameras.at("rccb_right").width == imaging::Rig::make(cfg.scale).rccb_right.width);
  CHECK(c.extra["gated_sensor"]["passive_exposure_night_us"][1].get<double>() == 1745.0);
}

TEST_CASE("own layout: corrupt or inconsistent files are rejected") {
  const std::string root = "/tmp/gatedrccb_test_layout_bad";
  data::prepare_root(root, false);
  imaging::SimConfig cfg;
  cfg.scale = 0.05;
  cfg.lidar_scans = 2;
  const std::string id = data::frame_id(0);
  data::write_frame(root, id, imaging::simulate_frame(1, 0, cfg));
  write_text(root + "/lidar_vls128_gated_left/" + id + ".npy", "\x93NUMPY garbage");
  CHECK_THROWS_AS(data::read_frame(root, id), Error);
  data::write_frame(root, id, imaging::simulate_frame(1, 0, cfg));
  write_text(root + "/meta/" + id + ".json", "{\"no_daytime\": 1}");
  CHECK_GR_ERROR(data::read_frame(root, id), "read_frame:", "daytime");
  data::write_frame(root, id, imaging::simulate_frame(1, 0, cfg));
  io::save_npy(root + "/depth_gated_left/" + id + ".npy", Tensor<float>::full({1, 4, 4}, NAN));
  CHECK_THROWS_AS(data::read_frame(root, id), Error);
  write_text(root + "/splits/bad.txt", "000001 dusk\n");
  CHECK_GR_ERROR(data::read_split(root, "bad"), "read_split:", "dusk");
  write_text(root + "/splits/bad.txt", "00x001\n");
  CHECK_GR_ERROR(data::read_split(root, "bad"), "read_split:", "00x001");
}
