// The simulator (imaging/simulator.hpp): analytic depth of the ground plane and a wall, the image-formation
// convention end to end, stereo ground-truth consistency, LiDAR, day/night, the RCCB time offset, semantic
// classes against their geometry, lost cargo placement, and thread-count determinism. Small --scale throughout.
#include <doctest/doctest.h>

#include <cmath>
#include <set>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/imaging/simulator.hpp>

#include "gradcheck.hpp"

using namespace gatedrccb;
using namespace gatedrccb::imaging;

namespace {
Scene empty_scene(bool night) {
  Scene s;
  s.opt.night = night;
  s.road_left = -5.25, s.lanes = 3;
  s.speed = 0, s.time_offset = 0;
  return s;
}
// A fronto-parallel emissive/plain wall [x0,x1]×[y0,y1] at depth z (thin box).
void add_wall(Scene& s, double x0, double x1, double y0, double y1, double z, double nir, Vec3 emit = {},
              double thickness = 0.5) {
  Object o{SemanticClass::building, Texture::plain, {0.5, 0.5, 0.5}, nir, 1.0, emit, 0, 7};
  s.add(make_box({x0, y0, z}, {x1, y1, z + thickness}), s.add_object(o));
}
double mean(const Tensor<float>& t, int64_t c) {
  const int64_t hw = t.size(1) * t.size(2);
  double m = 0;
  for (int64_t i = 0; i < hw; ++i) m += t.data()[c * hw + i];
  return m / double(hw);
}
}  // namespace

TEST_CASE("depth of the ground plane and of a wall at known pixels") {
  Scene s = empty_scene(true);
  add_wall(s, -3, 3, 0, 6, 40.0, 0.5);
  s.bvh.build(s.prims);
  SimConfig cfg;
  cfg.scale = 0.1;
  cfg.night = true;
  const Rig rig = Rig::make(cfg.scale);
  const CameraModel& cam = rig.gated_left;
  Tensor<float> sl, pa, de, cl;
  imaging::detail::render_gated(s, cam, cfg, Generator(1), sl, pa, de, &cl);
  const int64_t W = cam.width, H = cam.height;
  int checked_ground = 0, checked_wall = 0;
  for (int64_t y = 0; y < H; ++y)
    for (int64_t x = 0; x < W; ++x) {
      const double d = de.data()[y * W + x];
      const double yw = cam.pos.y - (double(y) - cam.cy) / cam.fy * 40.0;  // height where the ray meets z = 40
      const double xw = (double(x) - cam.cx) / cam.fx * 40.0;
      if (yw > 0.01 && yw < 5.99 && std::abs(xw) < 2.99) {
        CHECK_CLOSE(d, 40.0, 0);  // 40 m is exact in float
        CHECK(cl.data()[y * W + x] == float(int(SemanticClass::building)));
        ++checked_wall;
      } else if (double(y) > cam.cy + 1 && yw < -0.01) {
        // Ground: z = h·f_y / (v − c_y).
        const double z = cam.pos.y * cam.fy / (double(y) - cam.cy);
        if (z < 39.5) {
          CHECK_CLOSE(d, z, 1.2e-7);  // the depth is a double rounded to float once: 2⁻²³
          ++checked_ground;
        }
      }
    }
  CHECK(checked_wall > 20);
  CHECK(checked_ground > 200);
}

TEST_CASE("noise-free gated values follow I = clip(alpha*C_k(z) + Lambda + D_k) in DN") {
  Scene s = empty_scene(true);  // night, no lights: Λ ≈ 0 except sky glow
  add_wall(s, -30, 30, -1, 30, 25.0, 0.2);
  s.bvh.build(s.prims);
  SimConfig cfg;
  cfg.scale = 0.05;
  cfg.night = true;
  cfg.gated.noise = false;
  const CameraModel cam = Rig::make(cfg.scale).gated_left;
  Tensor<float> sl, pa, de;
  imaging::detail::render_gated(s, cam, cfg, Generator(2), sl, pa, de, nullptr);
  const int64_t W = cam.width, HW = W * cam.height;
  const int64_t px = int64_t(std::lround(cam.cy)) * W + int64_t(std::lround(cam.cx));  // the centre ray hits the wall head-on
  const GatingConfig g = GatingConfig::defaults();
  for (int k = 0; k < 3; ++k) {
    const double z = de.data()[px];
    const Ray r = cam.ray(std::lround(cam.cx), std::lround(cam.cy));
    const double alpha = 0.2 * r.d.z;  // Lambertian cos at the camera
    const double want = std::round(std::min(1.0, alpha * gating_profile(g, k, z) + g.dark[size_t(k)]) * 1023.0);
    CHECK(std::abs(sl.data()[k * HW + px] - want) <= 1.0);
  }
  // Passive: the dark level only. DN are integers and the noise is off, so exactly 87 (the old ±2 % was ±1.7 DN).
  CHECK_CLOSE(pa.data()[px], 87.0, 0);
}

TEST_CASE("left/right ground-truth depth agree through the disparity d = f b / z") {
  SimConfig cfg;
  cfg.scale = 0.1;
  Generator g = Generator(11).split(0).split(0);
  const Scene s = generate_scene(g, SceneOptions{});
  const Rig rig = Rig::make(cfg.scale);
  Tensor<float> sl, pa, dl, dr;
  imaging::detail::render_gated(s, rig.gated_left, cfg, Generator(1), sl, pa, dl, nullptr);
  imaging::detail::render_gated(s, rig.gated_right, cfg, Generator(2), sl, pa, dr, nullptr);
  const int64_t W = rig.gated_left.width, H = rig.gated_left.height;
  int64_t n = 0, ok = 0;
  for (int64_t y = 0; y < H; ++y)
    for (int64_t x = 0; x < W; ++x) {
      const double z = dl.data()[y * W + x];
      if (!(z > 0)) continue;
      const double xr = double(x) - rig.gated_left.fx * rig.baseline_gated / z;
      const int64_t xi = int64_t(std::lround(xr));
      if (xi < 0 || xi >= W || std::abs(xr - double(xi)) > 0.05) continue;  // only where the match is a pixel centre
      ++n;
      if (std::abs(dr.data()[y * W + xi] - z) <= 0.01 * z + 0.01) ++ok;
    }
  CHECK(n > 200);
  CHECK(double(ok) / double(n) > 0.9);  // the rest: occlusions visible in one view only
}

TEST_CASE("frames: LiDAR sparse ⊂ dense, ranges, night darker than day, determinism over threads") {
  SimConfig cfg;
  cfg.scale = 0.05;
  cfg.lidar_scans = 6;
  const int before = get_num_threads();
  set_num_threads(1);
  const FrameData a = simulate_frame(5, 2, cfg);
  set_num_threads(2);
  const int64_t blocks0 = gatedrccb::detail::multi_block_calls().load();
  const FrameData b = simulate_frame(5, 2, cfg);
  CHECK(gatedrccb::detail::multi_block_calls().load() > blocks0);  // really split into several blocks
  set_num_threads(before);
  for (auto [x, y] : {std::pair{&a.gated_left, &b.gated_left}, {&a.gated_right, &b.gated_right},
                      {&a.passive_left, &b.passive_left}, {&a.rccb_left, &b.rccb_left}, {&a.rccb_right, &b.rccb_right},
                      {&a.depth_left, &b.depth_left}, {&a.semantic_left, &b.semantic_left},
                      {&a.lidar_sparse, &b.lidar_sparse}, {&a.lidar_dense, &b.lidar_dense}})
    CHECK(x->to_vector() == y->to_vector());

  const auto sp = a.lidar_sparse.to_vector(), de = a.lidar_dense.to_vector(), ex = a.depth_left.to_vector();
  int64_t ns = 0, nd = 0;
  for (size_t i = 0; i < sp.size(); ++i) {
    if (sp[i] > 0) {
      ++ns;
      CHECK(de[i] == sp[i]);
      CHECK(sp[i] <= 200.0f);
      CHECK(std::abs(sp[i] - ex[i]) <= 0.01f * ex[i] + 0.15f);
    }
    if (de[i] > 0) {
      ++nd;
      CHECK(de[i] <= 220.0f);
    }
  }
  CHECK(ns > 20);
  CHECK(nd > ns);

  SimConfig night = cfg;
  night.night = true;
  const FrameData n = simulate_frame(5, 2, night);
  CHECK(mean(n.passive_left, 0) < mean(a.passive_left, 0));
  CHECK(mean(n.passive_left, 1) < mean(a.passive_left, 1));
  CHECK(mean(n.passive_right, 1) < mean(a.passive_right, 1));
  // The scene itself does not depend on day/night.
  CHECK(n.depth_left.to_vector() == a.depth_left.to_vector());
}

TEST_CASE("the RCCB time offset moves the RCCB view by v*t") {
  Scene s = empty_scene(true);
  add_wall(s, 1.5, 2.5, 0.5, 1.5, 10.0, 0.0, {5, 5, 5}, 0.001);  // thin self-luminous square, ahead right
  s.speed = 30.0, s.time_offset = 0.02;                    // 0.6 m during the offset
  s.bvh.build(s.prims);
  SimConfig cfg;
  cfg.scale = 0.1;
  cfg.night = true;
  cfg.rccb.noise = false;
  cfg.flash_power = 0;
  const CameraModel cam = Rig::make(cfg.scale).rccb_left;
  auto left_edge = [&](const Vec3& shift) {
    Tensor<float> img;
    imaging::detail::render_rccb(s, cam, shift, cfg, Generator(3), img, nullptr);
    const int64_t W = cam.width, row = int64_t(std::lround(cam.cy - cam.fy * (1.0 - cam.pos.y) / 10.0));
    for (int64_t x = 0; x < W; ++x)
      if (img.data()[row * W + x] > 0.5f) return double(x);
    return -1.0;
  };
  const Vec3 shift = rccb_capture_shift(s);
  CHECK_CLOSE(shift.z, 0.6, 1e-14);
  const double u0 = left_edge({}), u1 = left_edge(shift);
  CHECK(std::abs(u0 - (cam.fx * 1.5 / 10.0 + cam.cx)) <= 1.0);
  CHECK(std::abs(u1 - (cam.fx * 1.5 / (10.0 - 0.6) + cam.cx)) <= 1.0);
  CHECK(u1 - u0 > 3.0);
}

TEST_CASE("over a batch of seeds every class appears and each class has the depth of its own geometry") {
  SimConfig cfg;
  cfg.scale = 0.2;
  const CameraModel cam = Rig::make(cfg.scale).gated_left;
  std::set<int> seen;
  int cargo_pixels = 0;
  for (uint64_t seed = 0; seed < 12; ++seed) {
    Generator g = Generator(seed).split(0).split(0);
    const Scene s = generate_scene(g, SceneOptions{});
    // Lost cargo: on the road surface, inside the road, 50–200 m ahead.
    REQUIRE(!s.cargo_objects.empty());
    for (const Primitive& p : s.prims)
      for (int32_t o : s.cargo_objects)
        if (p.object == o) {
          CHECK_CLOSE_ABS(p.box_lo().y, 0.0, 0, 1e-12);
          const double xc = 0.5 * (p.box_lo().x + p.box_hi().x), zc = 0.5 * (p.box_lo().z + p.box_hi().z);
          CHECK(xc > s.road_left);
          CHECK(xc < s.road_right());
          CHECK(zc >= 50.0);
          CHECK(zc <= 200.0);
        }
    Tensor<float> sl, pa, de, cl;
    imaging::detail::render_gated(s, cam, cfg, Generator(seed), sl, pa, de, &cl);
    const int64_t W = cam.width, H = cam.height;
    for (int64_t y = 0; y < H; y += 1)
      for (int64_t x = 0; x < W; x += 1) {
        const int c = int(cl.data()[y * W + x]);
        seen.insert(c);
        const double d = de.data()[y * W + x];
        if (c == int(SemanticClass::cargo)) {
          ++cargo_pixels;
          CHECK(d >= 49.0);
          CHECK(d <= 201.0);
        }
        if ((x + y) % 5) continue;  // re-intersect a subset
        const Ray ray = cam.ray(double(x), double(y));
        if (c == int(SemanticClass::sky)) {
          CHECK(d == 0.0);
          CHECK(s.cast(ray).prim == -1);
          continue;
        }
        // Nearest hit among this class's geometry only (the ground for road/marking/terrain).
        double best = INFINITY;
        if (c == int(SemanticClass::road) || c == int(SemanticClass::marking) || c == int(SemanticClass::terrain)) {
          if (ray.d.y < 0) best = -ray.o.y / ray.d.y;
        }
        for (const Primitive& p : s.prims) {
          if (int(s.objects[size_t(p.object)].cls) != c) continue;
          double t;
          Vec3 n;
          const Vec3 inv{1 / ray.d.x, 1 / ray.d.y, 1 / ray.d.z};
          if (imaging::detail::intersect_primitive(ray, inv, p, best, t, n)) best = std::min(best, t);
        }
        CHECK_CLOSE(best * ray.d.z, d, 1.2e-7);  // d: a double depth rounded to float once
      }
  }
  for (int c = 0; c < kNumClasses; ++c) CHECK_MESSAGE(seen.count(c) == 1, "class never seen: " << class_name(c));
  CHECK(cargo_pixels > 0);
}

TEST_CASE("RCCB mosaic and demosaicing") {
  Tensor<float> img = Tensor<float>::empty({3, 6, 8});
  for (int64_t c = 0; c < 3; ++c)
    for (int64_t i = 0; i < 48; ++i) img.data()[c * 48 + i] = float(10 * (c + 1));
  const Tensor<float> raw = rccb_mosaic(img);
  CHECK(raw.data()[0] == 10.f);   // R at (0, 0)
  CHECK(raw.data()[1] == 20.f);   // C at (0, 1)
  CHECK(raw.data()[9] == 30.f);   // B at (1, 1)
  const Tensor<float> back = rccb_demosaic(raw);
  CHECK(back.to_vector() == img.to_vector());  // constant channels survive exactly
  CHECK_GR_ERROR(rccb_mosaic(Tensor<float>::zeros({1, 4, 4})), "rccb_mosaic:", "[1,4,4]");
  CHECK_GR_ERROR(rccb_demosaic(Tensor<float>::zeros({3, 4, 4})), "rccb_demosaic:", "[3,4,4]");
}

TEST_CASE("the rig and its scaling") {
  const Rig r = Rig::make(1.0);
  CHECK(r.gated_left.width == 1280);
  CHECK(r.gated_left.height == 720);
  CHECK(r.rccb_left.width == 3840);
  CHECK_CLOSE(r.gated_left.fx, 2401.082713, 0);
  CHECK_CLOSE(r.rccb_left.fx, 3 * 2401.082713, 0);
  CHECK_CLOSE(r.gated_right.pos.x - r.gated_left.pos.x, 0.76, 1e-15);
  CHECK_CLOSE(r.rccb_right.pos.x - r.rccb_left.pos.x, 0.76, 1e-15);
  CHECK(r.rccb_left.pos.y > r.gated_left.pos.y);
  const Rig q = Rig::make(0.25);
  CHECK(q.gated_left.width == 320);
  CHECK_CLOSE(q.gated_left.fx, 2401.082713 / 4, 1e-15);
  CHECK_GR_ERROR(Rig::make(0.0), "Rig::make:", "scale");
}

TEST_CASE("at night the RCCB camera sees the 808 nm flash through its NIR leakage") {
  Scene s = empty_scene(true);
  Object o{SemanticClass::building, Texture::plain, {0.0, 0.0, 0.0}, 0.8, 1.0, {}, 0, 7};  // black in the visible
  s.add(make_box({-20, -1, 30}, {0.0, 30, 30.5}), s.add_object(o));                        // left half of the view
  s.bvh.build(s.prims);
  SimConfig cfg;
  cfg.scale = 0.05;
  cfg.night = true;
  cfg.rccb.noise = false;
  const CameraModel cam = Rig::make(cfg.scale).rccb_left;
  const int64_t W = cam.width, HW = W * cam.height, row = 2;  // a row above the horizon: wall on the left, sky right
  for (double flash : {30.0, 0.0}) {
    cfg.flash_power = flash;
    Tensor<float> img;
    imaging::detail::render_rccb(s, cam, {}, cfg, Generator(4), img, nullptr);
    const float wall = img.data()[HW + row * W + 1], sky = img.data()[HW + row * W + W - 2];  // clear channel
    if (flash > 0) CHECK(wall > 1.5f * sky);
    else CHECK(wall < sky);
  }
}
