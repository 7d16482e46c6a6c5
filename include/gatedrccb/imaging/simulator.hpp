#pragma once
// The simulator (docs/IMAGING.md, docs/SIMULATOR.md): renders one procedural scene (scene.hpp) with the paper's four-camera
// rig by ray casting — gated stereo (3 active slices + 2 passive HDR captures, 10-bit), RCCB stereo (3× the gated
// resolution, tone-mapped R/C/B and optionally the raw mosaic), exact depth and semantic classes in the left gated
// view, a sparse VLS-128-like LiDAR scan and an accumulated dense LiDAR map projected into the left gated view.
//
// Rig (defaults at --scale 1): gated 1280×720 with the Gated Stereo rectified intrinsics (f = 2401.08 px,
// c = (703.05, 263.59), docs/GATED.md); RCCB 3840×2160, the same field of view (f, c × 3); both stereo
// baselines 0.76 m; the gated rig 1.1 m above the road, the RCCB rig 0.1 m above it; the LiDAR on the roof,
// 0.8 m above and 0.5 m behind the gated camera. All cameras look along +z (rectified, no rotation).
// Time: the gated frame is captured at t = 0; the RCCB frame t_off later (0–20 ms, the paper §3.2), so with ego
// speed v the RCCB rig has moved by v·t_off along +z (scene is static): X_{c→g} at capture = nominal + v·t_off.
//
// Units: radiance in arbitrary linear units (Lambertian L = ρ·E/π; the sun gives E = π, so a sunlit white
// surface facing the sun has L = 1). Gated intensities follow docs/IMAGING.md's convention (gated_image.hpp).
// Determinism: the scene comes from Generator(seed).split(frame) (sequential draws); every pixel's noise from
// block(index) of a per-capture stream; rows are rendered in parallel blocks that only write their own rows, and
// the RCCB exposure statistic is summed per row and combined in row order. Same seed -> identical bytes for any
// thread count.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "../core/parallel.hpp"
#include "../core/tensor.hpp"
#include "../geometry/intrinsics.hpp"
#include "gating.hpp"
#include "scene.hpp"
#include "sensors.hpp"
#include "texture.hpp"

namespace gatedrccb::imaging {

// A camera of the rig: its pinhole intrinsics are geometry's (K, the resize rule, project/backproject), plus a
// name and where it sits in the world.
struct CameraModel : geometry::Intrinsics {
  std::string name;
  Vec3 pos;  // optical centre in the world frame at t = 0 (world y is up; the optical frame's y is down)
  // Ray through pixel centre (col, row) from the camera at `pos + shift`.
  Ray ray(double col, double row, const Vec3& shift = {}) const {
    const auto p = backproject(col, row, 1.0);
    const Vec3 d{p[0], -p[1], 1.0};
    return {pos + shift, d.normalized()};
  }
};

struct Rig {
  CameraModel gated_left, gated_right, rccb_left, rccb_right;
  Vec3 lidar;
  double baseline_gated = 0.76, baseline_rccb = 0.76;
  double scale = 1.0;

  // The camera whose full-resolution intrinsics are `full`, at `s` times that resolution (rounded, at least 1
  // pixel; fx, cx follow the rounded size, geometry::Intrinsics::resized).
  static CameraModel scaled(std::string name, const geometry::Intrinsics& full, double s, Vec3 pos) {
    CameraModel c;
    static_cast<geometry::Intrinsics&>(c) = full.resized(std::max<int64_t>(1, int64_t(std::lround(double(full.width) * s))),
                                                         std::max<int64_t>(1, int64_t(std::lround(double(full.height) * s))));
    c.name = std::move(name);
    c.pos = pos;
    return c;
  }
  // The default rig at `scale` (1: full resolution).
  static Rig make(double scale = 1.0, double camera_height = 1.1) {
    check(scale > 0 && scale <= 1.0, "Rig::make", "scale must be in (0, 1], got ", scale);
    Rig r;
    r.scale = scale;
    const double f = 2401.082713;
    const geometry::Intrinsics gated(f, f, 703.048393, 263.593332, 1280, 720);
    const geometry::Intrinsics rccb = gated.scaled(3, 3);  // the same field of view at 3× the resolution
    const Vec3 gl{0, camera_height, 0};
    r.gated_left = scaled("gated_left", gated, scale, gl);
    r.gated_right = scaled("gated_right", gated, scale, gl + Vec3{r.baseline_gated, 0, 0});
    const Vec3 cl = gl + Vec3{0, 0.1, 0};
    r.rccb_left = scaled("rccb_left", rccb, scale, cl);
    r.rccb_right = scaled("rccb_right", rccb, scale, cl + Vec3{r.baseline_rccb, 0, 0});
    r.lidar = gl + Vec3{0.38, 0.8, -0.5};
    return r;
  }
};

struct SimConfig {
  double scale = 0.25;
  bool night = false;
  double fog = 0.0;  // σ [1/m]; 0.0 clear; 0.03 ≈ 100 m meteorological visibility
  GatedSensorConfig gated;
  RccbSensorConfig rccb;
  bool raw_mosaic = false;
  int lidar_scans = 12;  // accumulated scans for the dense map (the first one is the sparse scan)
  double sparse_max_range = 200.0, dense_max_range = 220.0;
  double lidar_noise_m = 0.02;
  double flash_power = 30.0;     // 808 nm flash as seen (ungated) by the RCCB camera: E = P·cos/(z² + 1)
  double fog_backscatter = 0.05;  // gated backscatter per unit σ (normalised units per metre of profile)
};

// One rendered frame. Gated images in DN (0..1023), RCCB tone-mapped in [0, 1], depth in metres (0 = sky / none).
struct FrameData {
  Tensor<float> gated_left, gated_right;      // 3×H×W
  Tensor<float> passive_left, passive_right;  // 2×H×W (short, long exposure)
  Tensor<float> rccb_left, rccb_right;        // 3×H'×W' (R, C, B)
  Tensor<float> rccb_raw_left, rccb_raw_right;  // 1×H'×W' linear mosaic in 16-bit DN (raw_mosaic only)
  Tensor<float> depth_left, depth_right;      // 1×H×W z-depth [m]
  Tensor<float> semantic_left;                // 1×H×W class ids
  Tensor<float> lidar_sparse, lidar_dense;    // 1×H×W [m], 0 = no return
  bool night = false;
  double fog = 0, speed = 0, time_offset = 0;
  uint64_t seed = 0, frame = 0;
  Scene scene;
};

// What a ray sees at its first hit (the renderer and the tests share this).
struct SurfacePoint {
  bool sky = true;
  SemanticClass cls = SemanticClass::sky;
  double t = 0;   // along the ray
  Vec3 p, n;
  std::array<double, 3> rgb{0, 0, 0};
  double nir = 0, retro = 1;
  Vec3 emit;
  double emit_nir = 0;
  int32_t object = -1;  // -2: ground
};

inline SurfacePoint surface(const Scene& s, const Ray& ray) {
  SurfacePoint sp;
  const Hit h = s.cast(ray);
  if (h.prim == -1) return sp;
  sp.sky = false;
  sp.t = h.t;
  sp.p = ray.o + ray.d * h.t;
  sp.n = h.n;
  if (h.prim == -2) {
    sp.object = -2;
    sp.cls = s.ground_class(sp.p.x, sp.p.z);
    Object o;
    o.seed = s.ground_seed;
    if (sp.cls == SemanticClass::marking) {
      o.tex = Texture::asphalt, o.rgb = {0.7, 0.7, 0.68}, o.nir = 0.6, o.retro = 2.5;
    } else if (sp.cls == SemanticClass::terrain) {
      o.tex = Texture::grass, o.rgb = {0.06, 0.11, 0.04}, o.nir = 0.45;
    } else {
      sp.cls = sp.cls == SemanticClass::kerb ? SemanticClass::road : sp.cls;
      o.tex = Texture::asphalt, o.rgb = {0.09, 0.09, 0.095}, o.nir = 0.16;
    }
    const TextureSample ts = sample_texture(o, sp.p, sp.n);
    sp.rgb = {o.rgb.x * ts.rgb * ts.tint.x, o.rgb.y * ts.rgb * ts.tint.y, o.rgb.z * ts.rgb * ts.tint.z};
    sp.nir = std::min(1.0, o.nir * ts.nir), sp.retro = o.retro;
    return sp;
  }
  const Primitive& pr = s.prims[size_t(h.prim)];
  const Object& o = s.objects[size_t(pr.object)];
  sp.object = pr.object;
  sp.cls = o.cls;
  const TextureSample ts = sample_texture(o, sp.p, sp.n);
  sp.rgb = {o.rgb.x * ts.rgb * ts.tint.x, o.rgb.y * ts.rgb * ts.tint.y, o.rgb.z * ts.rgb * ts.tint.z};
  for (double& c : sp.rgb) c = std::min(1.0, c);
  sp.nir = std::min(1.0, o.nir * ts.nir), sp.retro = o.retro;
  sp.emit = o.emit, sp.emit_nir = o.emit_nir;
  return sp;
}

namespace detail {

struct Irradiance {
  std::array<double, 3> rgb{0, 0, 0};
  double nir = 0;
};

// Ambient irradiance at a surface point (sun + sky by day; street lights, headlights and sky glow at night).
inline Irradiance ambient_irradiance(const Scene& s, const SurfacePoint& sp) {
  Irradiance e;
  constexpr double pi = 3.14159265358979323846;
  if (!s.opt.night) {
    const double cs = sp.n.dot(s.sun);
    double sun = 0;
    if (cs > 0 && !s.occluded({sp.p + sp.n * 1e-4, s.sun}, 1e4)) sun = cs;
    const double sky = 0.5 + 0.5 * sp.n.y;
    e.rgb = {pi * (1.0 * sun + 0.20 * sky), pi * (0.96 * sun + 0.24 * sky), pi * (0.88 * sun + 0.32 * sky)};
    e.nir = pi * (0.9 * sun + 0.08 * sky);
    return e;
  }
  const double glow = 0.0008 * (0.5 + 0.5 * sp.n.y);
  e.rgb = {pi * glow, pi * glow, pi * 1.4 * glow};
  e.nir = pi * 0.2 * glow;
  for (const PointLight& L : s.lights) {
    const Vec3 d = L.p - sp.p;
    const double dist2 = d.dot(d), dist = std::sqrt(dist2);
    const Vec3 l = d * (1.0 / dist);
    const double c = sp.n.dot(l);
    if (c <= 0) continue;
    double spot = 1.0;
    if (L.cos_cut > -1) {
      const double ca = -(l.dot(L.axis));
      if (ca <= L.cos_cut) continue;
      const double t = (ca - L.cos_cut) / (1.0 - L.cos_cut);
      spot = t * t * (3 - 2 * t);
    }
    const double k = c * spot / (dist2 + 0.25);
    e.rgb[0] += L.rgb.x * k, e.rgb[1] += L.rgb.y * k, e.rgb[2] += L.rgb.z * k;
    e.nir += L.nir * k;
  }
  return e;
}

inline std::array<double, 3> sky_rgb(const Scene& s, const Vec3& d) {
  if (s.opt.night) return {0.0006, 0.0007, 0.0012};
  const double up = std::max(0.0, d.y);
  return {0.45 - 0.25 * up, 0.6 - 0.25 * up, 0.95 - 0.15 * up};
}
inline double sky_nir(const Scene& s) { return s.opt.night ? 0.0001 : 0.12; }

// Koschmieder: what the camera receives through fog of density σ over distance d, with airlight a.
inline double fog_mix(double l, double a, double sigma, double d) {
  if (sigma <= 0) return l;
  const double tr = std::exp(-sigma * d);
  return l * tr + a * (1 - tr);
}

inline int64_t grain_rows(int64_t width) { return std::max<int64_t>(1, 2048 / std::max<int64_t>(width, 1)); }

// Renders one gated camera: slices (3×H×W DN), passive captures (2×H×W DN), z-depth and classes (1×H×W).
inline void render_gated(const Scene& s, const CameraModel& cam, const SimConfig& cfg, const Generator& noise,
                         Tensor<float>& slices, Tensor<float>& passive, Tensor<float>& depth, Tensor<float>* classes) {
  const int64_t W = cam.width, H = cam.height, HW = W * H;
  slices = Tensor<float>::empty({3, H, W});
  passive = Tensor<float>::empty({2, H, W});
  depth = Tensor<float>::empty({1, H, W});
  if (classes) *classes = Tensor<float>::empty({1, H, W});
  GatingConfig gc = cfg.gated.gating;
  gc.sigma = cfg.fog;
  // Fog backscatter into each slice: σ·∫ C_k^σ(z) dz (the gate suppresses most of it beyond slice 0).
  std::array<double, 3> back{0, 0, 0};
  if (cfg.fog > 0)
    for (int k = 0; k < 3; ++k) {
      double acc = 0;
      for (double z = 0.25; z < kMaxRange; z += 0.5) acc += gating_profile(gc, k, z) * 0.5;
      back[size_t(k)] = cfg.fog_backscatter * cfg.fog * acc;
    }
  const auto& exps = cfg.night ? cfg.gated.exposure_night_us : cfg.gated.exposure_day_us;
  const double air_nir = cfg.night ? 0.0002 : 0.25;
  float *sl = slices.data(), *pa = passive.data(), *de = depth.data(), *cl = classes ? classes->data() : nullptr;
  parallel_for(0, H, grain_rows(W), [&](int64_t r0, int64_t r1) {
    for (int64_t y = r0; y < r1; ++y)
      for (int64_t x = 0; x < W; ++x) {
        const int64_t i = y * W + x;
        const Ray ray = cam.ray(double(x), double(y));
        const SurfacePoint sp = surface(s, ray);
        double z = 0, dist = 1e9, alpha = 0, lnir;
        if (sp.sky) {
          lnir = sky_nir(s);
        } else {
          dist = sp.t;
          z = sp.t * ray.d.z;
          const double cosc = std::max(0.0, -sp.n.dot(ray.d));
          alpha = std::min(1.0, sp.nir * cosc) * sp.retro;
          const Irradiance e = ambient_irradiance(s, sp);
          lnir = sp.nir * e.nir / 3.14159265358979323846 + sp.emit_nir;
        }
        const double l_obs = fog_mix(lnir, air_nir, cfg.fog, sp.sky ? 1e9 : dist);
        const double lambda = cfg.gated.passive_gain * cfg.gated.ambient_us * l_obs;
        for (int k = 0; k < 3; ++k) {
          const double c = sp.sky ? 0.0 : gating_profile(gc, k, z);
          const double sig = alpha * c + lambda + back[size_t(k)];
          sl[k * HW + i] = float(gated_sample_dn(sig, gc.dark[size_t(k)], cfg.gated, noise.split(uint64_t(k)), uint64_t(i)));
        }
        for (int e = 0; e < 2; ++e) {
          const double sig = cfg.gated.passive_gain * exps[size_t(e)] * l_obs;
          pa[e * HW + i] = float(gated_sample_dn(sig, cfg.gated.passive_dark, cfg.gated, noise.split(uint64_t(3 + e)), uint64_t(i)));
        }
        de[i] = float(z);
        if (cl) cl[i] = float(int(sp.cls));
      }
  });
}

// Renders one RCCB camera at pose shift `shift`: tone-mapped R, C, B (3×H×W in [0, 1]) and the linear mosaic.
inline void render_rccb(const Scene& s, const CameraModel& cam, const Vec3& shift, const SimConfig& cfg,
                        const Generator& noise, Tensor<float>& out, Tensor<float>* raw) {
  const int64_t W = cam.width, H = cam.height, HW = W * H;
  std::vector<double> lin(size_t(3 * HW));
  std::vector<double> row_log(size_t(H), 0.0);
  const double e_per_unit = cfg.night ? cfg.rccb.e_per_unit_night : cfg.rccb.e_per_unit_day;
  const std::array<double, 3> air = cfg.night ? std::array<double, 3>{0.0008, 0.0008, 0.001}
                                              : std::array<double, 3>{0.7, 0.72, 0.75};
  const Vec3 flash_pos = cam.pos;  // the flash is at the front of the car; close enough to the cameras
  parallel_for(0, H, grain_rows(W), [&](int64_t r0, int64_t r1) {
    for (int64_t y = r0; y < r1; ++y) {
      double acc = 0;
      for (int64_t x = 0; x < W; ++x) {
        const int64_t i = y * W + x;
        const Ray ray = cam.ray(double(x), double(y), shift);
        const SurfacePoint sp = surface(s, ray);
        std::array<double, 3> rgb;
        double nir;
        if (sp.sky) {
          rgb = sky_rgb(s, ray.d);
          nir = sky_nir(s);
          for (int c = 0; c < 3; ++c) rgb[size_t(c)] = fog_mix(rgb[size_t(c)], air[size_t(c)], cfg.fog, 1e9);
        } else {
          const Irradiance e = ambient_irradiance(s, sp);
          const Vec3 fd = sp.p - (flash_pos + shift);
          const double fz2 = fd.dot(fd);
          const double cosf = std::max(0.0, -sp.n.dot(ray.d));
          const double flash = cfg.flash_power * cosf / (fz2 + 1.0) * std::exp(-2.0 * cfg.fog * std::sqrt(fz2));
          constexpr double ipi = 0.31830988618379067154;
          rgb = {sp.rgb[0] * e.rgb[0] * ipi + sp.emit.x, sp.rgb[1] * e.rgb[1] * ipi + sp.emit.y,
                 sp.rgb[2] * e.rgb[2] * ipi + sp.emit.z};
          nir = sp.nir * e.nir * ipi + sp.emit_nir + sp.nir * sp.retro * flash * ipi;
          for (int c = 0; c < 3; ++c) rgb[size_t(c)] = fog_mix(rgb[size_t(c)], air[size_t(c)], cfg.fog, sp.t);
          nir = fog_mix(nir, air[0] * 0.3, cfg.fog, sp.t);
        }
        const auto resp = rccb_response(rgb, nir, cfg.rccb);
        for (int c = 0; c < 3; ++c)
          lin[size_t(c * HW + i)] = rccb_noisy(resp[size_t(c)], e_per_unit, cfg.rccb, noise.split(uint64_t(c)), uint64_t(i));
        acc += std::log(1e-6 + lin[size_t(HW + i)]);
      }
      row_log[size_t(y)] = acc;
    }
  });
  double tot = 0;
  for (double v : row_log) tot += v;  // row order: independent of the thread count
  const double logavg = std::exp(tot / double(HW));
  const double scale = cfg.rccb.key / std::max(logavg, 1e-6);
  out = Tensor<float>::empty({3, H, W});
  float* o = out.data();
  for (int64_t i = 0; i < 3 * HW; ++i) o[i] = float(tone_map(lin[size_t(i)], scale));
  if (raw) {
    // 16-bit linear mosaic: the exposure maps the log-average to 1/64 of full scale (6 stops of headroom).
    *raw = Tensor<float>::empty({1, H, W});
    const double k = 65535.0 / 64.0 * scale / cfg.rccb.key * 0.18;
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x)
        raw->data()[y * W + x] = float(std::min(65535.0, std::round(lin[size_t(rccb_cfa(y, x) * HW + y * W + x)] * k)));
  }
}

// VLS-128-like beam elevations [deg]: 96 beams in [−6°, +4°], 20 in [−25°, −6°), 12 in (+4°, +15°].
inline std::vector<double> vls128_elevations() {
  std::vector<double> e;
  for (int i = 0; i < 20; ++i) e.push_back(-25.0 + 19.0 * i / 20.0);
  for (int i = 0; i < 96; ++i) e.push_back(-6.0 + 10.0 * i / 96.0);
  for (int i = 0; i < 12; ++i) e.push_back(4.0 + 11.0 * (i + 1) / 12.0);
  return e;
}

// Casts `scans` LiDAR sweeps (scan 0 from the current position, scan j from v·0.1·j metres behind, with the beams
// shifted by j/scans of their spacing) over the left gated camera's field of view and projects the returns into
// it. A return counts when the camera sees the same surface there (|z − exact| ≤ 1 % + 5 cm), as in refined ground
// truth. sparse: scan 0 up to sparse_max; dense: all scans up to dense_max, sparse values take precedence.
// In fog the range shrinks to where the two-way transmission falls below ≈ 0.2 %.
inline void render_lidar(const Scene& s, const Rig& rig, const SimConfig& cfg, const Tensor<float>& exact,
                         const Generator& noise, Tensor<float>& sparse, Tensor<float>& dense) {
  const CameraModel& cam = rig.gated_left;
  const int64_t W = cam.width, H = cam.height;
  sparse = Tensor<float>::zeros({1, H, W});
  dense = Tensor<float>::zeros({1, H, W});
  const auto elev = vls128_elevations();
  const double deg = 3.14159265358979323846 / 180.0;
  const double az_lo = -std::atan((cam.cx + 1) / cam.fx) / deg - 1.0, az_hi = std::atan((W - cam.cx + 1) / cam.fx) / deg + 1.0;
  const double az_step = 0.2;
  const int64_t naz = int64_t(std::ceil((az_hi - az_lo) / az_step));
  const int64_t nbeam = int64_t(elev.size()), per_scan = naz * nbeam;
  const int scans = std::max(1, cfg.lidar_scans);
  const float* ex = exact.data();
  struct Ret {
    int64_t px = -1;
    float z = 0;
  };
  std::vector<Ret> rets(size_t(per_scan) * size_t(scans));
  parallel_for(0, int64_t(rets.size()), 1024, [&](int64_t b, int64_t e) {
    for (int64_t r = b; r < e; ++r) {
      const int64_t scan = r / per_scan, q = r % per_scan, bi = q / naz, ai = q % naz;
      const double frac = double(scan) / double(scans);
      const double e0 = elev[size_t(bi)];
      const double e1 = bi + 1 < nbeam ? elev[size_t(bi + 1)] : e0 + 0.9;
      const double el = (e0 + frac * (e1 - e0)) * deg, az = (az_lo + (ai + frac) * az_step) * deg;
      const Vec3 o = rig.lidar - Vec3{0, 0, s.speed * 0.1 * double(scan)};
      const Vec3 d{std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az)};
      double maxr = scan == 0 ? cfg.sparse_max_range : cfg.dense_max_range;
      // Fog: a return needs its two-way transmission exp(−2σr) above ≈ 0.2 % (≈ 3.1/σ; 100 m at σ = 0.03).
      if (cfg.fog > 0) maxr = std::min(maxr, 3.1 / cfg.fog);
      const Hit h = s.cast({o, d}, maxr + 20.0);
      if (h.prim == -1) continue;
      const auto nn = Generator::box_muller(noise.block(uint64_t(r)));
      const double range = h.t + cfg.lidar_noise_m * nn[0];
      const Vec3 p = o + d * range;
      const double zc = p.z - cam.pos.z;
      if (zc < 1.0 || zc > maxr) continue;
      const auto uv = cam.project(p.x - cam.pos.x, -(p.y - cam.pos.y), zc);
      const int64_t col = int64_t(std::lround(uv[0])), row = int64_t(std::lround(uv[1]));
      if (col < 0 || col >= W || row < 0 || row >= H) continue;
      const double zx = ex[row * W + col];
      if (!(zx > 0) || std::abs(zc - zx) > 0.01 * zx + 0.05) continue;
      rets[size_t(r)] = {row * W + col, float(zc)};
    }
  });
  float *sp = sparse.data(), *dp = dense.data();
  for (size_t r = 0; r < rets.size(); ++r) {
    if (rets[r].px < 0) continue;
    float* buf = int64_t(r) < per_scan ? sp : dp;
    float& cell = buf[rets[r].px];
    if (cell == 0 || rets[r].z < cell) cell = rets[r].z;  // nearest return wins (order-independent)
  }
  for (int64_t i = 0; i < W * H; ++i)
    if (sp[i] > 0) dp[i] = sp[i];
}

}  // namespace detail

// The RCCB rig's translation at capture relative to t = 0: the ego moved v·t_off along +z.
inline Vec3 rccb_capture_shift(const Scene& s) { return {0, 0, s.speed * s.time_offset}; }

// Renders frame `frame` of the sequence seeded by `seed`.
inline FrameData simulate_frame(uint64_t seed, uint64_t frame, const SimConfig& cfg) {
  check(cfg.fog >= 0 && std::isfinite(cfg.fog), "simulate_frame", "fog density must be >= 0, got ", cfg.fog);
  const Rig rig = Rig::make(cfg.scale);
  Generator root = Generator(seed).split(frame);
  Generator sg = root.split(0);
  SceneOptions so;
  so.night = cfg.night;
  so.fog_sigma = cfg.fog;
  FrameData f;
  f.scene = generate_scene(sg, so);
  f.night = cfg.night, f.fog = cfg.fog, f.seed = seed, f.frame = frame;
  f.speed = f.scene.speed, f.time_offset = f.scene.time_offset;
  const Scene& s = f.scene;
  detail::render_gated(s, rig.gated_left, cfg, root.split(1), f.gated_left, f.passive_left, f.depth_left, &f.semantic_left);
  detail::render_gated(s, rig.gated_right, cfg, root.split(2), f.gated_right, f.passive_right, f.depth_right, nullptr);
  const Vec3 shift = rccb_capture_shift(s);
  detail::render_rccb(s, rig.rccb_left, shift, cfg, root.split(3), f.rccb_left, cfg.raw_mosaic ? &f.rccb_raw_left : nullptr);
  detail::render_rccb(s, rig.rccb_right, shift, cfg, root.split(4), f.rccb_right, cfg.raw_mosaic ? &f.rccb_raw_right : nullptr);
  detail::render_lidar(s, rig, cfg, f.depth_left, root.split(5), f.lidar_sparse, f.lidar_dense);
  return f;
}

}  // namespace gatedrccb::imaging
