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

  const data::Sample<float> r = data::read_frame(root, id);
  CHECK(r.ids == std::vector<std::string>{id});
  CHECK(r.night.item() == 0.f);
  CHECK(r.ego_speed.item() == float(f.speed));
  CHECK(r.time_offset.item() == float(f.time_offset));
  const auto g = f.gated_left.to_vector(), rg = r.gated_left.to_vector();
  REQUIRE(g.size() == rg.size());
  // Integer DN through a 16-bit PNG, then divided by 1023 once in double and once in float: within a float rounding.
  for (size_t i = 0; i < g.size(); ++i) CHECK_CLOSE(rg[i], g[i] / 1023.0f, 1.2e-7);
  CHECK(r.depth_left.to_vector() == f.depth_left.to_vector());
  CHECK(r.lidar_sparse.to_vector() == f.lidar_sparse.to_vector());
  CHECK(r.semantic.to_vector() == f.semantic_left.to_vector());
  CHECK(r.lidar_dense.to_vector() == f.lidar_dense.to_vector());
  const auto pas = f.passive_right.to_vector(), rpas = r.passive_right.to_vector();
  REQUIRE(r.passive_right.shape() == Shape{2, f.passive_right.size(1), f.passive_right.size(2)});
  for (size_t i = 0; i < pas.size(); ++i) CHECK_CLOSE(rpas[i], pas[i] / 1023.0f, 1.2e-7);
  const auto sp = f.lidar_sparse.to_vector(), sv = r.lidar_sparse_valid.to_vector();
  for (size_t i = 0; i < sp.size(); ++i) CHECK(sv[i] == (sp[i] > 0 ? 1.f : 0.f));
  // The calibration, read from calib.json into K per camera and the poses in the gated-left frame.
  const imaging::Rig rig = imaging::Rig::make(cfg.scale);
  const auto kg = r.K_gated_left.to_vector(), kc = r.K_rccb_right.to_vector();
  CHECK(kg[0] == float(rig.gated_left.fx));
  CHECK(kg[2] == float(rig.gated_left.cx));
  CHECK(kg[5] == float(rig.gated_left.cy));
  CHECK(kc[0] == float(rig.rccb_right.fx));
  CHECK(kc[8] == 1.f);
  CHECK(r.T_gl_gr.to_vector()[3] == float(rig.baseline_gated));
  CHECK(r.T_gl_cr.to_vector()[3] == float(rig.baseline_rccb));
  CHECK(r.T_gl_cl.to_vector()[7] == -0.1f);  // 0.1 m above the gated camera; the optical frame's y points down
  CHECK_FALSE(r.ambient_left.defined());
  // The layout as a Dataset: train_day holds frame 3 only; its sample is read_frame's, in double here.
  const data::OwnDataset<double> ds(root, "train_day");
  REQUIRE(ds.size() == 1);
  const data::Sample<double> rd = ds.get(0);
  CHECK(rd.ids == r.ids);
  const auto rgd = rd.gated_left.to_vector();
  for (size_t i = 0; i < rg.size(); i += 5) CHECK(rgd[i] == double(rg[i]));
  CHECK(rd.T_gl_gr.to_vector()[3] == double(float(rig.baseline_gated)));
  CHECK_GR_ERROR(ds.get(1), "Dataset::get", "index 1");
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
