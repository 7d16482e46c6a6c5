#pragma once
// Procedural driving scenes for the simulator (docs/IMAGING.md, "The simulator"): a straight road with lanes and lane
// markings, kerbs, terrain, guard rails, buildings, street-light poles, signs, trees, vehicles, pedestrians and
// "lost cargo" (boxes and tyres lying on the road 50–200 m ahead, the paper's application), sky at infinity.
// Everything is drawn from one Generator (sequential draws, so a seed gives one scene whatever the thread count).
// Each object carries its semantic class, an RGB reflectance (linear), an NIR albedo (808 nm) and a procedural
// texture; surfaces are Lambertian except the retro-reflective markings and sign faces.
// World frame: x right, y up, z forward; the ego camera rig sits near x = 0 and looks along +z.
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "../core/generator.hpp"
#include "scene_geometry.hpp"

namespace gatedrccb::imaging {

// The semantic classes written to the class map (uint8 values). docs/IMAGING.md lists road ... sky; terrain (the ground
// beside the road) is one more, since every pixel must have a class.
enum class SemanticClass : uint8_t {
  road = 0, marking, kerb, rail, building, pole, sign, tree, vehicle, pedestrian, cargo, sky, terrain, count
};
inline constexpr int kNumClasses = int(SemanticClass::count);
inline const char* class_name(int c) {
  static const char* names[] = {"road", "marking", "kerb", "rail", "building", "pole", "sign", "tree",
                                "vehicle", "pedestrian", "cargo", "sky", "terrain"};
  return c >= 0 && c < kNumClasses ? names[c] : "unknown";
}

enum class Texture : uint8_t { plain, asphalt, grass, facade, bark, foliage, paint, cloth, cardboard, rubber, metal };

struct Object {
  SemanticClass cls = SemanticClass::building;
  Texture tex = Texture::plain;
  Vec3 rgb{0.3, 0.3, 0.3};  // linear reflectance in R, G, B
  double nir = 0.3;         // albedo at 808 nm
  double retro = 1.0;       // gain of the (co-located) flash return: > 1 for retro-reflectors
  Vec3 emit{0, 0, 0};       // self-emission (tail lights, lamp heads) at night, linear RGB radiance
  double emit_nir = 0;
  uint32_t seed = 0;        // texture seed
};

struct PointLight {
  Vec3 p;
  Vec3 rgb;       // radiant intensity per channel (arbitrary linear units; see simulator.hpp)
  double nir = 0;
  Vec3 axis{0, 0, 0};  // spot axis (zero: isotropic)
  double cos_cut = -1;  // spot: intensity × smoothstep over cos angle from cos_cut to 1
};

struct SceneOptions {
  bool night = false;
  double fog_sigma = 0.0;  // attenuation [1/m] (0: clear)
};

struct Scene {
  std::vector<Primitive> prims;
  std::vector<Object> objects;
  std::vector<PointLight> lights;  // night lights (street lights, ego headlights)
  Bvh bvh;
  SceneOptions opt;
  // Road: lanes of lane_width between x = road_left and road_left + lanes·lane_width.
  double road_left = -5.25, lane_width = 3.5, kerb_width = 0.3, kerb_height = 0.15;
  int lanes = 3;
  double ground_end = 320.0;  // the ground plane ends here (beyond: sky)
  uint32_t ground_seed = 1;
  // Daylight: unit vector towards the sun, its elevation [rad].
  Vec3 sun{0.3, 0.8, -0.5};
  // Ego motion: speed [m/s] along +z and the RCCB–gated time offset [s] (the RCCB pose moves by v·t).
  double speed = 15.0, time_offset = 0.01;
  // Indices of the lost-cargo objects (for tests and the demo).
  std::vector<int32_t> cargo_objects;

  double road_right() const { return road_left + lanes * lane_width; }

  // Closest hit of the ray with anything (ground included), t < tmax.
  Hit cast(const Ray& ray, double tmax = 1e9) const {
    Hit h;
    h.t = tmax;
    if (ray.d.y < -1e-12) {
      const double t = -ray.o.y / ray.d.y;
      const double z = ray.o.z + ray.d.z * t;
      if (t > 1e-7 && t < h.t && z < ground_end && z > -60.0) h.t = t, h.prim = -2, h.n = {0, 1, 0};
    }
    bvh.intersect(prims, ray, h);
    if (h.prim == -1) h.t = std::numeric_limits<double>::infinity();
    return h;
  }
  // True when anything blocks the segment o -> o + d·tmax.
  bool occluded(const Ray& ray, double tmax) const {
    const Hit h = cast(ray, tmax);
    return h.prim != -1;
  }
  // Class of the ground at world (x, z).
  SemanticClass ground_class(double x, double z) const;

  void add(const Primitive& p, int32_t obj) {
    Primitive q = p;
    q.object = obj;
    prims.push_back(q);
  }
  int32_t add_object(const Object& o) {
    objects.push_back(o);
    return int32_t(objects.size() - 1);
  }
};

inline Primitive make_box(Vec3 lo, Vec3 hi) {
  Primitive p;
  p.shape = Shape3::box, p.lo = lo, p.hi = hi;
  return p;
}
inline Primitive make_cyl_y(double x, double z, double r, double y0, double y1) {
  Primitive p;
  p.shape = Shape3::cylinder_y, p.c = {x, 0, z}, p.r = r, p.lo = {0, y0, 0}, p.hi = {0, y1, 0};
  return p;
}
inline Primitive make_cyl_x(double y, double z, double r, double x0, double x1) {
  Primitive p;
  p.shape = Shape3::cylinder_x, p.c = {0, y, z}, p.r = r, p.lo = {x0, 0, 0}, p.hi = {x1, 0, 0};
  return p;
}
inline Primitive make_sphere(Vec3 c, double r) {
  Primitive p;
  p.shape = Shape3::sphere, p.c = c, p.r = r;
  return p;
}

// Lane lines: solid at the road edges, dashed (3 m of every 12 m) between lanes; 0.15 m wide.
inline SemanticClass Scene::ground_class(double x, double z) const {
  const double rl = road_left, rr = road_right();
  if (x < rl - kerb_width || x > rr + kerb_width) return SemanticClass::terrain;
  if (x < rl || x > rr) return SemanticClass::kerb;  // kerb tops are boxes; this is only their footprint
  for (int i = 0; i <= lanes; ++i) {
    const double lx = rl + i * lane_width + (i == 0 ? 0.25 : i == lanes ? -0.25 : 0.0);
    if (std::abs(x - lx) < 0.075) {
      if (i == 0 || i == lanes) return SemanticClass::marking;
      const double m = std::fmod(z + 1000.0, 12.0);
      if (m < 3.0) return SemanticClass::marking;
    }
  }
  return SemanticClass::road;
}

namespace detail {
inline double uni(Generator& g, double lo, double hi) { return lo + (hi - lo) * g.uniform(); }
inline bool chance(Generator& g, double p) { return g.uniform() < p; }
}  // namespace detail

// Draws one scene. The draws are sequential, so the result depends only on the generator's state.
inline Scene generate_scene(Generator& g, const SceneOptions& opt) {
  using detail::chance;
  using detail::uni;
  Scene s;
  s.opt = opt;
  s.lanes = 2 + int(g.randint(3));  // 2–4 lanes
  const int ego_lane = int(g.randint(uint64_t(s.lanes)));
  s.road_left = -(ego_lane + 0.5) * s.lane_width;
  s.ground_seed = uint32_t(g.randint(1u << 30));
  const double el = uni(g, 0.25, 1.0), az = uni(g, -1.2, 1.2);
  s.sun = Vec3{std::cos(el) * std::sin(az), std::sin(el), -std::cos(el) * std::cos(az)}.normalized();
  s.speed = uni(g, 5.0, 30.0);
  s.time_offset = uni(g, 0.0, 0.02);  // the paper: up to 20 ms
  const double rl = s.road_left, rr = s.road_right();
  auto seed = [&]() { return uint32_t(g.randint(1u << 30)); };

  // Kerbs along both road edges.
  {
    Object k{SemanticClass::kerb, Texture::plain, {0.32, 0.31, 0.30}, 0.35, 1.0, {}, 0, seed()};
    const int32_t o = s.add_object(k);
    s.add(make_box({rl - s.kerb_width, 0, -50}, {rl, s.kerb_height, s.ground_end}), o);
    s.add(make_box({rr, 0, -50}, {rr + s.kerb_width, s.kerb_height, s.ground_end}), o);
  }
  // Guard rails (highway-like scenes) on one or both sides, with posts every 4 m up to 160 m.
  const bool rails = chance(g, 0.6);
  for (int side = 0; side < 2 && rails; ++side) {
    if (side == 1 && chance(g, 0.4)) continue;
    const double x = side == 0 ? rl - s.kerb_width - 0.6 : rr + s.kerb_width + 0.6;
    Object r{SemanticClass::rail, Texture::metal, {0.55, 0.56, 0.58}, 0.55, 1.0, {}, 0, seed()};
    const int32_t o = s.add_object(r);
    s.add(make_box({x - 0.05, 0.55, -20}, {x + 0.05, 0.85, s.ground_end}), o);
    for (double z = 2.0; z < 160.0; z += 4.0) s.add(make_box({x - 0.06, 0, z}, {x + 0.06, 0.55, z + 0.12}), o);
  }
  // Buildings: a row on each side with gaps (suburban/urban) unless open highway.
  const bool urban = chance(g, 0.7);
  for (int side = 0; side < 2 && urban; ++side) {
    double z = uni(g, -10, 10);
    while (z < 280) {
      const double len = uni(g, 8, 30), depth = uni(g, 8, 20), h = uni(g, 5, 28), setback = uni(g, 3, 12);
      if (chance(g, 0.8)) {
        const double x0 = side == 0 ? rl - s.kerb_width - setback - depth : rr + s.kerb_width + setback;
        const double base = uni(g, 0.25, 0.6);
        Object b{SemanticClass::building, Texture::facade,
                 {base * uni(g, 0.8, 1.2), base * uni(g, 0.75, 1.05), base * uni(g, 0.6, 1.0)},
                 uni(g, 0.3, 0.6), 1.0, {}, 0, seed()};
        const int32_t o = s.add_object(b);
        s.add(make_box({x0, 0, z}, {x0 + depth, h, z + len}), o);
      }
      z += len + uni(g, 2, 15);
    }
  }
  // Trees between the road and the buildings.
  const int ntrees = int(g.randint(12)) + 2;
  for (int i = 0; i < ntrees; ++i) {
    const int side = int(g.randint(2));
    const double x = side == 0 ? rl - s.kerb_width - uni(g, 1.5, 3.0) : rr + s.kerb_width + uni(g, 1.5, 3.0);
    const double z = uni(g, 5, 220), h = uni(g, 2.0, 4.0), cr = uni(g, 1.2, 2.8);
    Object trunk{SemanticClass::tree, Texture::bark, {0.12, 0.08, 0.05}, 0.3, 1.0, {}, 0, seed()};
    Object crown{SemanticClass::tree, Texture::foliage, {0.05, 0.13, 0.04}, 0.55, 1.0, {}, 0, seed()};
    s.add(make_cyl_y(x, z, uni(g, 0.12, 0.3), 0, h + 0.5 * cr), s.add_object(trunk));
    s.add(make_sphere({x, h + cr, z}, cr), s.add_object(crown));
  }
  // Street-light poles every ~35 m on one side; the lamp heads are lights at night.
  const int pole_side = int(g.randint(2));
  const double pole_gap = uni(g, 28, 45);
  for (double z = uni(g, 5, 25); z < 260; z += pole_gap) {
    const double x = pole_side == 0 ? rl - s.kerb_width - 1.0 : rr + s.kerb_width + 1.0;
    Object p{SemanticClass::pole, Texture::metal, {0.4, 0.4, 0.42}, 0.4, 1.0, {}, 0, seed()};
    const int32_t o = s.add_object(p);
    s.add(make_cyl_y(x, z, 0.09, 0, 8.0), o);
    const double arm = pole_side == 0 ? 1.5 : -1.5;
    Object lamp = p;
    lamp.emit = opt.night ? Vec3{2.0, 1.7, 1.2} : Vec3{};
    const int32_t ol = s.add_object(lamp);
    s.add(make_box({std::min(x, x + arm) - 0.1, 7.85, z - 0.25}, {std::max(x, x + arm) + 0.1, 8.05, z + 0.25}), ol);
    PointLight L;
    L.p = {x + arm, 7.7, z};
    L.rgb = {1.0, 0.85, 0.6};  // warm LED: ≈ 0.016 irradiance 8 m below (daylight: π)
    L.nir = 0.05;
    s.lights.push_back(L);
  }
  // Signs: a post (pole) and a retro-reflective plate (sign).
  const int nsigns = 1 + int(g.randint(3));
  for (int i = 0; i < nsigns; ++i) {
    const int side = int(g.randint(2));
    const double x = side == 0 ? rl - s.kerb_width - 1.3 : rr + s.kerb_width + 1.3;
    const double z = uni(g, 10, 150), w = uni(g, 0.6, 1.6), hh = uni(g, 0.6, 1.2);
    Object post{SemanticClass::pole, Texture::metal, {0.4, 0.4, 0.42}, 0.4, 1.0, {}, 0, seed()};
    s.add(make_cyl_y(x, z + 0.05, 0.04, 0, 2.2), s.add_object(post));
    const int colour = int(g.randint(3));
    const Vec3 rgb = colour == 0 ? Vec3{0.05, 0.15, 0.6} : colour == 1 ? Vec3{0.7, 0.05, 0.05} : Vec3{0.8, 0.8, 0.8};
    Object plate{SemanticClass::sign, Texture::plain, rgb, 0.7, 4.0, {}, 0, seed()};
    s.add(make_box({x - 0.5 * w, 2.2, z - 0.02}, {x + 0.5 * w, 2.2 + hh, z}), s.add_object(plate));
  }
  // Lost cargo: 1–3 boxes or tyres on the road, 50–200 m ahead; the lane it is in stays free of vehicles in front.
  const int ncargo = 1 + int(g.randint(3));
  std::vector<std::array<double, 3>> keep_free;  // lane x, z
  for (int i = 0; i < ncargo; ++i) {
    const int lane = int(g.randint(uint64_t(s.lanes)));
    const double x = rl + (lane + 0.5) * s.lane_width + uni(g, -1.0, 1.0), z = uni(g, 50, 200);
    const bool tyre = chance(g, 0.4);
    int32_t o;
    if (tyre) {
      Object t{SemanticClass::cargo, Texture::rubber, {0.03, 0.03, 0.03}, 0.1, 1.0, {}, 0, seed()};
      o = s.add_object(t);
      if (chance(g, 0.5)) s.add(make_cyl_y(x, z, 0.34, 0, 0.22), o);  // lying flat
      else s.add(make_cyl_x(0.34, z, 0.34, x - 0.11, x + 0.11), o);   // standing, rolling direction along z
    } else {
      const double a = uni(g, 0.3, 0.8), b = uni(g, 0.3, 0.8), c = uni(g, 0.25, 0.6);
      Object t{SemanticClass::cargo, Texture::cardboard, {0.42, 0.30, 0.17}, 0.55, 1.0, {}, 0, seed()};
      o = s.add_object(t);
      s.add(make_box({x - 0.5 * a, 0, z - 0.5 * b}, {x + 0.5 * a, c, z + 0.5 * b}), o);
    }
    s.cargo_objects.push_back(o);
    keep_free.push_back({double(lane), z, 0});
  }
  // Vehicles in the lanes, 8–220 m ahead (not in front of cargo in its lane).
  const int nveh = 1 + int(g.randint(7));
  for (int i = 0; i < nveh; ++i) {
    const int lane = int(g.randint(uint64_t(s.lanes)));
    const double z = uni(g, 8, 220);
    bool blocked = false;
    for (const auto& kf : keep_free)
      if (int(kf[0]) == lane && z < kf[1] + 6) blocked = true;
    if (blocked) continue;
    const double xc = rl + (lane + 0.5) * s.lane_width + uni(g, -0.3, 0.3);
    const bool truck = chance(g, 0.2);
    const double w = truck ? 2.5 : uni(g, 1.7, 1.95), len = truck ? uni(g, 7, 12) : uni(g, 3.8, 4.8);
    const double h = truck ? uni(g, 3.0, 3.8) : uni(g, 0.75, 0.95);
    const double base = uni(g, 0.04, 0.7);
    const Vec3 paint{base * uni(g, 0.3, 1.0), base * uni(g, 0.3, 1.0), base * uni(g, 0.3, 1.0)};
    Object body{SemanticClass::vehicle, Texture::paint, paint, uni(g, 0.2, 0.6), 1.0, {}, 0, seed()};
    const int32_t ob = s.add_object(body);
    s.add(make_box({xc - 0.5 * w, 0.3, z}, {xc + 0.5 * w, 0.3 + h, z + len}), ob);
    if (!truck) {
      Object cabin{SemanticClass::vehicle, Texture::plain, {0.05, 0.05, 0.06}, 0.08, 1.0, {}, 0, seed()};
      s.add(make_box({xc - 0.45 * w, 0.3 + h, z + 0.25 * len}, {xc + 0.45 * w, 0.3 + h + 0.55, z + 0.8 * len}),
            s.add_object(cabin));
    }
    Object wheel{SemanticClass::vehicle, Texture::rubber, {0.03, 0.03, 0.03}, 0.1, 1.0, {}, 0, seed()};
    const int32_t ow = s.add_object(wheel);
    for (double wz : {z + 0.7, z + len - 0.7}) s.add(make_cyl_x(0.32, wz, 0.32, xc - 0.5 * w - 0.02, xc + 0.5 * w + 0.02), ow);
    Object tail{SemanticClass::vehicle, Texture::plain, {0.5, 0.03, 0.03}, 0.5, 3.0,
                opt.night ? Vec3{1.5, 0.05, 0.03} : Vec3{}, opt.night ? 0.05 : 0.0, seed()};
    const int32_t ot = s.add_object(tail);
    for (double sx : {-1.0, 1.0})
      s.add(make_box({xc + sx * 0.5 * w - (sx > 0 ? 0.3 : 0.0), 0.8, z - 0.02},
                     {xc + sx * 0.5 * w + (sx > 0 ? 0.0 : 0.3), 1.0, z}), ot);
  }
  // Pedestrians on the pavement or crossing near the kerb.
  const int nped = int(g.randint(5));
  for (int i = 0; i < nped; ++i) {
    const int side = int(g.randint(2));
    const double x = side == 0 ? rl - s.kerb_width - uni(g, 0.3, 1.3) : rr + s.kerb_width + uni(g, 0.3, 1.3);
    const double z = uni(g, 6, 120), h = uni(g, 1.5, 1.9);
    Object cloth{SemanticClass::pedestrian, Texture::cloth,
                 {uni(g, 0.05, 0.6), uni(g, 0.05, 0.6), uni(g, 0.05, 0.6)}, uni(g, 0.2, 0.6), 1.0, {}, 0, seed()};
    Object skin{SemanticClass::pedestrian, Texture::plain, {0.55, 0.4, 0.32}, 0.5, 1.0, {}, 0, seed()};
    s.add(make_cyl_y(x, z, 0.22, 0, h - 0.25), s.add_object(cloth));
    s.add(make_sphere({x, h - 0.12, z}, 0.12), s.add_object(skin));
  }
  // Ego headlights (night): two spots 0.7 m above the road at the front of the car, aimed slightly down.
  if (opt.night)
    for (double sx : {-0.75, 0.75}) {
      PointLight L;
      L.p = {sx, 0.7, 1.5};
      L.rgb = {25, 25, 23};  // ≈ 0.06 irradiance at 20 m on axis
      L.nir = 1.0;
      L.axis = Vec3{0, -0.03, 1}.normalized();
      L.cos_cut = std::cos(0.45);
      s.lights.push_back(L);
    }
  s.bvh.build(s.prims);
  return s;
}

}  // namespace gatedrccb::imaging
