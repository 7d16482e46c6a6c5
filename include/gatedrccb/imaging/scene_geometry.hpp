#pragma once
// Analytic ray casting for the procedural scene simulator: axis-aligned boxes, cylinders (vertical or along x),
// spheres and the ground plane y = 0, with a bounding-volume hierarchy over the primitives' boxes. World frame:
// x right, y up, z forward (the direction of travel); the road is the plane y = 0.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace gatedrccb::imaging {

struct Vec3 {
  double x = 0, y = 0, z = 0;
  Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  double dot(const Vec3& o) const { return x * o.x + y * o.y + z * o.z; }
  double norm() const { return std::sqrt(dot(*this)); }
  Vec3 normalized() const {
    const double n = norm();
    return n > 0 ? *this * (1.0 / n) : *this;
  }
  double operator[](int i) const { return i == 0 ? x : i == 1 ? y : z; }
};

struct Ray {
  Vec3 o, d;  // origin, unit direction
};

enum class Shape3 : uint8_t { box, cylinder_y, cylinder_x, sphere };

// One primitive. For a box: lo/hi corners. Cylinder_y: axis through (c.x, ·, c.z), radius r, y in [lo.y, hi.y].
// Cylinder_x: axis through (·, c.y, c.z), radius r, x in [lo.x, hi.x]. Sphere: centre c, radius r.
struct Primitive {
  Shape3 shape = Shape3::box;
  Vec3 lo, hi, c;
  double r = 0;
  int32_t object = -1;    // index into Scene::objects (material, class, colours)
  Vec3 box_lo() const {
    switch (shape) {
      case Shape3::box: return lo;
      case Shape3::cylinder_y: return {c.x - r, lo.y, c.z - r};
      case Shape3::cylinder_x: return {lo.x, c.y - r, c.z - r};
      default: return {c.x - r, c.y - r, c.z - r};
    }
  }
  Vec3 box_hi() const {
    switch (shape) {
      case Shape3::box: return hi;
      case Shape3::cylinder_y: return {c.x + r, hi.y, c.z + r};
      case Shape3::cylinder_x: return {hi.x, c.y + r, c.z + r};
      default: return {c.x + r, c.y + r, c.z + r};
    }
  }
};

struct Hit {
  double t = std::numeric_limits<double>::infinity();
  int32_t prim = -1;  // -1: none; -2: the ground plane
  Vec3 n;             // unit normal facing the ray origin
};

namespace detail {
inline bool ray_aabb(const Ray& ray, const Vec3& inv, const Vec3& lo, const Vec3& hi, double tmax, double& tnear) {
  double t0 = 1e-9, t1 = tmax;
  for (int a = 0; a < 3; ++a) {
    double ta = (lo[a] - ray.o[a]) * inv[a], tb = (hi[a] - ray.o[a]) * inv[a];
    if (ta > tb) std::swap(ta, tb);
    if (ta > t0) t0 = ta;
    if (tb < t1) t1 = tb;
    if (t0 > t1) return false;
  }
  tnear = t0;
  return true;
}

// Closest t in (eps, tmax) of the ray with primitive p; fills the normal.
inline bool intersect_primitive(const Ray& ray, const Vec3& inv, const Primitive& p, double tmax, double& t, Vec3& n) {
  constexpr double eps = 1e-7;
  switch (p.shape) {
    case Shape3::box: {
      double t0 = eps, t1 = tmax;
      int ax0 = -1;
      double s0 = 0;
      for (int a = 0; a < 3; ++a) {
        const double o = ray.o[a], iv = inv[a];
        double ta = (p.lo[a] - o) * iv, tb = (p.hi[a] - o) * iv;
        double sa = -1;
        if (ta > tb) std::swap(ta, tb), sa = 1;
        if (ta > t0) t0 = ta, ax0 = a, s0 = sa;
        if (tb < t1) t1 = tb;
        if (t0 > t1) return false;
      }
      if (ax0 < 0) return false;  // origin inside the box: ignore (the simulator never starts rays inside)
      t = t0;
      n = {ax0 == 0 ? s0 : 0.0, ax0 == 1 ? s0 : 0.0, ax0 == 2 ? s0 : 0.0};
      return true;
    }
    case Shape3::sphere: {
      const Vec3 oc = ray.o - p.c;
      const double b = oc.dot(ray.d), c = oc.dot(oc) - p.r * p.r, disc = b * b - c;
      if (disc < 0) return false;
      const double s = std::sqrt(disc);
      double tt = -b - s;
      if (tt <= eps) tt = -b + s;
      if (tt <= eps || tt >= tmax) return false;
      t = tt;
      n = (ray.o + ray.d * tt - p.c) * (1.0 / p.r);
      if (n.dot(ray.d) > 0) n = n * -1.0;
      return true;
    }
    default: {
      // Cylinder along axis a (y or x) with the cross-section in the other two coordinates (u, v).
      const bool ay = p.shape == Shape3::cylinder_y;
      const double ou = ay ? ray.o.x - p.c.x : ray.o.y - p.c.y, ov = ray.o.z - p.c.z;
      const double du = ay ? ray.d.x : ray.d.y, dv = ray.d.z;
      const double oa = ay ? ray.o.y : ray.o.x, da = ay ? ray.d.y : ray.d.x;
      const double alo = ay ? p.lo.y : p.lo.x, ahi = ay ? p.hi.y : p.hi.x;
      double best = tmax;
      bool found = false;
      Vec3 bn;
      const double A = du * du + dv * dv;
      if (A > 1e-18) {
        const double B = ou * du + ov * dv, C = ou * ou + ov * ov - p.r * p.r, disc = B * B - A * C;
        if (disc >= 0) {
          const double s = std::sqrt(disc);
          for (double tt : {(-B - s) / A, (-B + s) / A}) {
            if (tt <= eps || tt >= best) continue;
            const double a = oa + da * tt;
            if (a < alo || a > ahi) continue;
            const double u = ou + du * tt, v = ov + dv * tt;
            best = tt, found = true;
            bn = ay ? Vec3{u / p.r, 0, v / p.r} : Vec3{0, u / p.r, v / p.r};
            break;
          }
        }
      }
      if (std::abs(da) > 1e-18) {  // caps
        for (double ac : {alo, ahi}) {
          const double tt = (ac - oa) / da;
          if (tt <= eps || tt >= best) continue;
          const double u = ou + du * tt, v = ov + dv * tt;
          if (u * u + v * v > p.r * p.r) continue;
          best = tt, found = true;
          bn = ay ? Vec3{0, ac == ahi ? 1.0 : -1.0, 0} : Vec3{ac == ahi ? 1.0 : -1.0, 0, 0};
        }
      }
      if (!found) return false;
      t = best;
      n = bn.dot(ray.d) > 0 ? bn * -1.0 : bn;
      return true;
    }
  }
}
}  // namespace detail

// Bounding-volume hierarchy over primitive boxes (median split on the longest axis; leaves of <= 4).
class Bvh {
 public:
  struct Node {
    Vec3 lo, hi;
    int32_t left = -1, right = -1, first = 0, count = 0;  // leaf when count > 0
  };
  void build(const std::vector<Primitive>& prims) {
    nodes_.clear();
    index_.resize(prims.size());
    for (size_t i = 0; i < prims.size(); ++i) index_[i] = int32_t(i);
    los_.resize(prims.size()), his_.resize(prims.size());
    for (size_t i = 0; i < prims.size(); ++i) los_[i] = prims[i].box_lo(), his_[i] = prims[i].box_hi();
    if (!prims.empty()) build_node(0, int32_t(prims.size()));
  }
  // Closest hit with t < tmax among the primitives (not the ground).
  void intersect(const std::vector<Primitive>& prims, const Ray& ray, Hit& hit) const {
    if (nodes_.empty()) return;
    const Vec3 inv{1.0 / ray.d.x, 1.0 / ray.d.y, 1.0 / ray.d.z};
    int32_t stack[64];
    int sp = 0;
    stack[sp++] = 0;
    while (sp) {
      const Node& nd = nodes_[size_t(stack[--sp])];
      double tn;
      if (!detail::ray_aabb(ray, inv, nd.lo, nd.hi, hit.t, tn)) continue;
      if (nd.count > 0) {
        for (int32_t i = nd.first; i < nd.first + nd.count; ++i) {
          const int32_t pi = index_[size_t(i)];
          double t;
          Vec3 n;
          if (detail::intersect_primitive(ray, inv, prims[size_t(pi)], hit.t, t, n) && t < hit.t) {
            hit.t = t, hit.prim = pi, hit.n = n;
          }
        }
      } else if (sp < 62) {
        stack[sp++] = nd.left;
        stack[sp++] = nd.right;
      }
    }
  }

 private:
  int32_t build_node(int32_t first, int32_t count) {
    Node nd;
    nd.lo = {1e300, 1e300, 1e300}, nd.hi = {-1e300, -1e300, -1e300};
    for (int32_t i = first; i < first + count; ++i) {
      const Vec3 &a = los_[size_t(index_[size_t(i)])], &b = his_[size_t(index_[size_t(i)])];
      nd.lo = {std::min(nd.lo.x, a.x), std::min(nd.lo.y, a.y), std::min(nd.lo.z, a.z)};
      nd.hi = {std::max(nd.hi.x, b.x), std::max(nd.hi.y, b.y), std::max(nd.hi.z, b.z)};
    }
    const int32_t me = int32_t(nodes_.size());
    nodes_.push_back(nd);
    if (count <= 4) {
      nodes_[size_t(me)].first = first, nodes_[size_t(me)].count = count;
      return me;
    }
    const Vec3 ext = nd.hi - nd.lo;
    const int axis = ext.x > ext.y && ext.x > ext.z ? 0 : ext.y > ext.z ? 1 : 2;
    auto centre = [&](int32_t pi) { return los_[size_t(pi)][axis] + his_[size_t(pi)][axis]; };
    const int32_t mid = first + count / 2;
    std::nth_element(index_.begin() + first, index_.begin() + mid, index_.begin() + first + count,
                     [&](int32_t a, int32_t b) { return centre(a) < centre(b) || (centre(a) == centre(b) && a < b); });
    const int32_t l = build_node(first, mid - first);
    const int32_t r = build_node(mid, first + count - mid);
    nodes_[size_t(me)].left = l, nodes_[size_t(me)].right = r;
    return me;
  }
  std::vector<Node> nodes_;
  std::vector<int32_t> index_;
  std::vector<Vec3> los_, his_;
};

}  // namespace gatedrccb::imaging
