// data/camera.hpp: the one conversion between the calibration file's records (CameraInfo, tf entries) and
// geometry's intrinsics and 4×4 poses, and the simulator's rig written through it.
#include <doctest/doctest.h>

#include <gatedrccb/data/camera.hpp>
#include <gatedrccb/data/own_layout_writer.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace gd = gatedrccb::data;
namespace geo = gatedrccb::geometry;

TEST_CASE("camera: CameraInfo <-> Intrinsics, rectified (P) or raw (K)") {
  const geo::Intrinsics k(2401.082713, 2400.5, 703.048393, 263.593332, 1280, 720);
  const gr::io::CameraInfo c = gd::camera_info_from_intrinsics("gated_right_optical", k, 0.76);
  CHECK(c.frame_id == "gated_right_optical");
  CHECK(c.width == 1280);
  CHECK(c.height == 720);
  CHECK(c.K[0] == k.fx);
  CHECK(c.K[4] == k.fy);
  CHECK(c.K[2] == k.cx);
  CHECK(c.K[5] == k.cy);
  CHECK(c.P[3] == -k.fx * 0.76);  // ROS: the right camera's P holds −fx·baseline
  const geo::Intrinsics r = gd::intrinsics_from_camera_info(c);
  CHECK(r.fx == k.fx);
  CHECK(r.fy == k.fy);
  CHECK(r.cx == k.cx);
  CHECK(r.cy == k.cy);
  CHECK(r.width == 1280);
  CHECK(r.height == 720);
  // A raw calibration whose rectified P differs from K: rectified reads P, raw reads K.
  gr::io::CameraInfo raw = c;
  raw.K = {2327.21974, 0, 668.001905, 0, 2321.645198, 261.468935, 0, 0, 1};
  CHECK(gd::intrinsics_from_camera_info(raw, true).cx == k.cx);
  CHECK(gd::intrinsics_from_camera_info(raw, false).cx == 668.001905);
  CHECK(gd::intrinsics_from_camera_info(raw, false).fy == 2321.645198);
  // No P at all (all zeros): K, even when the rectified intrinsics are asked for.
  raw.P = {};
  CHECK(gd::intrinsics_from_camera_info(raw, true).fx == 2327.21974);
  raw.K[1] = 3;  // skew
  CHECK_GR_ERROR(gd::intrinsics_from_camera_info(raw, false), "Intrinsics::from_K", "skew");
}

TEST_CASE("camera: tf entries as T_parent_child, the inverse direction inverted, missing ones named") {
  gr::io::Calibration c;
  // child rotated 90° about z (q = (0, 0, sin 45°, cos 45°)) and shifted by (1, 2, 3) in the parent frame
  const double s = std::sqrt(0.5);
  c.extrinsics.push_back({"a", "b", {1, 2, 3}, {0, 0, s, s}});
  const auto T = gd::calibration_pose<double>(c, "a", "b");
  REQUIRE(T.shape() == gr::Shape{4, 4});
  // the child's x axis is the parent's y axis; the child's origin sits at (1, 2, 3)
  const auto v = T.to_vector();
  CHECK_CLOSE_ABS(v[0], 0.0, 0, 1e-15);
  CHECK_CLOSE_ABS(v[4], 1.0, 1e-15, 0);
  CHECK(v[3] == 1.0);
  CHECK(v[7] == 2.0);
  CHECK(v[11] == 3.0);
  CHECK(v[15] == 1.0);
  // b -> a: the inverse maps the parent's point (1, 2, 3) to the child's origin
  const auto I = gd::calibration_pose<double>(c, "b", "a").to_vector();
  for (int r = 0; r < 3; ++r) CHECK_CLOSE_ABS(I[size_t(4 * r)] * 1 + I[size_t(4 * r + 1)] * 2 + I[size_t(4 * r + 2)] * 3 + I[size_t(4 * r + 3)], 0.0, 0, 1e-14);
  const auto E = gd::calibration_pose<float>(c, "b", "b").to_vector();
  for (int i = 0; i < 16; ++i) CHECK(E[size_t(i)] == (i % 5 == 0 ? 1.f : 0.f));
  CHECK_GR_ERROR(gd::calibration_pose<float>(c, "a", "c"), "calibration_pose", "'a'", "'c'");
}

TEST_CASE("camera: the simulated rig's calibration reads back as the rig's intrinsics and poses") {
  gr::imaging::SimConfig cfg;
  cfg.scale = 0.3;
  const auto rig = gr::imaging::Rig::make(cfg.scale);
  const gr::io::Calibration c = gd::rig_calibration(rig, cfg);
  for (const auto* m : {&rig.gated_left, &rig.gated_right, &rig.rccb_left, &rig.rccb_right}) {
    const geo::Intrinsics k = gd::intrinsics_from_camera_info(c.cameras.at(m->name));
    CHECK(k.fx == m->fx);
    CHECK(k.cx == m->cx);
    CHECK(k.cy == m->cy);
    CHECK(k.width == m->width);
  }
  // The RCCB camera keeps the gated field of view at 3× the resolution: fx/width is the same (to rounding of sizes).
  CHECK_CLOSE(rig.rccb_left.fx / double(rig.rccb_left.width), rig.gated_left.fx / double(rig.gated_left.width), 1e-3);
  const auto t = gd::calibration_pose<double>(c, "gated_left_optical", "gated_right_optical").to_vector();
  CHECK_CLOSE(t[3], rig.baseline_gated, 1e-15);
  const auto cl = gd::calibration_pose<double>(c, "gated_left_optical", "rccb_left_optical").to_vector();
  CHECK_CLOSE(cl[7], -0.1, 1e-12);  // the RCCB rig 0.1 m above the gated one: −y in the optical frame (y down)
}
