#pragma once
// Procedural textures: hash-based value noise (no state, so any pixel can be shaded by any thread) and the
// per-material patterns of the simulator (asphalt grain, grass, facades with windows, bark, foliage, ...).
// A texture returns a multiplier of the material's RGB reflectance and NIR albedo.
#include <cmath>
#include <cstdint>

#include "scene.hpp"

namespace gatedrccb::imaging {

namespace detail {
inline uint32_t hash3(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  uint32_t h = seed * 0x9E3779B1u ^ uint32_t(x) * 0x85EBCA77u ^ uint32_t(y) * 0xC2B2AE3Du ^ uint32_t(z) * 0x27D4EB2Fu;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  h *= 0x297A2D39u;
  h ^= h >> 15;
  return h;
}
inline double hash_unit(int32_t x, int32_t y, int32_t z, uint32_t seed) { return double(hash3(x, y, z, seed) >> 8) / 16777216.0; }
inline double smooth(double t) { return t * t * (3 - 2 * t); }
}  // namespace detail

// Trilinear value noise in [0, 1) on a unit lattice.
inline double value_noise(double x, double y, double z, uint32_t seed) {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int32_t ix = int32_t(fx), iy = int32_t(fy), iz = int32_t(fz);
  const double tx = detail::smooth(x - fx), ty = detail::smooth(y - fy), tz = detail::smooth(z - fz);
  double v = 0;
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = c >> 2;
    const double w = (dx ? tx : 1 - tx) * (dy ? ty : 1 - ty) * (dz ? tz : 1 - tz);
    v += w * detail::hash_unit(ix + dx, iy + dy, iz + dz, seed);
  }
  return v;
}

// Fractal sum of `oct` octaves, in [0, 1).
inline double fbm(const Vec3& p, double freq, int oct, uint32_t seed) {
  double v = 0, a = 0.5, s = 0;
  for (int o = 0; o < oct; ++o) {
    v += a * value_noise(p.x * freq, p.y * freq, p.z * freq, seed + uint32_t(o) * 7919u);
    s += a;
    a *= 0.5;
    freq *= 2.03;
  }
  return v / s;
}

struct TextureSample {
  double rgb = 1.0, nir = 1.0;  // multipliers
  Vec3 tint{1, 1, 1};           // per-channel colour shift (windows, leaves)
  bool window = false;
};

// The texture of object `o` at world point p with normal n.
inline TextureSample sample_texture(const Object& o, const Vec3& p, const Vec3& n) {
  TextureSample t;
  switch (o.tex) {
    case Texture::asphalt: {
      const double g = fbm(p, 3.0, 3, o.seed), patch = fbm(p, 0.08, 2, o.seed + 11);
      t.rgb = t.nir = 0.75 + 0.35 * g + 0.3 * (patch - 0.5);
      break;
    }
    case Texture::grass: {
      const double g = fbm(p, 1.5, 4, o.seed);
      t.rgb = 0.6 + 0.8 * g, t.nir = 0.8 + 0.4 * g;
      t.tint = {1.0 + 0.6 * (g - 0.5), 1.0, 1.0};
      break;
    }
    case Texture::facade: {
      // Floors of 3 m, windows 1.4 m wide every 2.6 m along the facade, on walls only.
      if (std::abs(n.y) < 0.5) {
        const double u = std::abs(n.x) > 0.5 ? p.z : p.x;
        const double fu = std::fmod(std::abs(u) + 100.0, 2.6), fv = std::fmod(p.y, 3.0);
        if (p.y > 0.8 && fu > 0.6 && fu < 2.0 && fv > 0.9 && fv < 2.3) {
          t.window = true;
          t.rgb = 0.15, t.nir = 0.15;
          t.tint = {0.6, 0.8, 1.1};
          break;
        }
      }
      const double g = fbm(p, 2.0, 3, o.seed);
      t.rgb = t.nir = 0.8 + 0.4 * g;
      break;
    }
    case Texture::bark: {
      const double g = fbm({p.x * 4, p.y * 0.5, p.z * 4}, 2.0, 3, o.seed);
      t.rgb = t.nir = 0.6 + 0.8 * g;
      break;
    }
    case Texture::foliage: {
      const double g = fbm(p, 2.5, 4, o.seed);
      t.rgb = 0.5 + 1.0 * g, t.nir = 0.7 + 0.6 * g;
      t.tint = {1.0, 1.0 + 0.4 * (g - 0.5), 1.0};
      break;
    }
    case Texture::paint: {
      const double g = fbm(p, 6.0, 2, o.seed);
      t.rgb = t.nir = 0.9 + 0.2 * g;
      break;
    }
    case Texture::cloth: {
      const double g = fbm(p, 8.0, 3, o.seed);
      t.rgb = t.nir = 0.7 + 0.6 * g;
      break;
    }
    case Texture::cardboard: {
      const double g = fbm(p, 10.0, 2, o.seed);
      const bool tape = std::abs(std::fmod(std::abs(p.x) * 10.0, 4.0) - 2.0) < 0.3 && n.y > 0.5;
      t.rgb = t.nir = tape ? 1.5 : 0.8 + 0.4 * g;
      break;
    }
    case Texture::rubber: {
      const double g = fbm(p, 20.0, 2, o.seed);
      t.rgb = t.nir = 0.8 + 0.4 * g;
      break;
    }
    case Texture::metal: {
      const double g = fbm(p, 4.0, 2, o.seed);
      t.rgb = t.nir = 0.85 + 0.3 * g;
      break;
    }
    default: break;
  }
  return t;
}

}  // namespace gatedrccb::imaging
