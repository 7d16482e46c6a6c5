#pragma once
// Forward-mode dual numbers with K tangents, for the Jacobians of the small closed-form maps of SE(3) (exp, log,
// Rodrigues): the per-pose code is written once, generic in its scalar, and run on Dual<K> in backward to get the
// exact derivative of the very formula forward evaluated (its Taylor branches included). A pose has 3 to 12
// inputs, so this costs microseconds per pose and keeps hand-derived Jacobians (easy to get wrong) out.
#include <array>
#include <cmath>

namespace gatedrccb {
namespace geometry {
namespace detail {

template <int K>
struct Dual {
  double v = 0;
  std::array<double, K> d{};
  Dual() = default;
  Dual(double x) : v(x) {}  // NOLINT: constants mix freely with duals
  static Dual var(double x, int i) {
    Dual r(x);
    r.d[size_t(i)] = 1;
    return r;
  }
};

inline double value(double x) { return x; }
template <int K>
double value(const Dual<K>& x) {
  return x.v;
}

template <int K>
Dual<K> operator+(const Dual<K>& a, const Dual<K>& b) {
  Dual<K> r(a.v + b.v);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = a.d[size_t(i)] + b.d[size_t(i)];
  return r;
}
template <int K>
Dual<K> operator-(const Dual<K>& a, const Dual<K>& b) {
  Dual<K> r(a.v - b.v);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = a.d[size_t(i)] - b.d[size_t(i)];
  return r;
}
template <int K>
Dual<K> operator-(const Dual<K>& a) {
  Dual<K> r(-a.v);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = -a.d[size_t(i)];
  return r;
}
template <int K>
Dual<K> operator*(const Dual<K>& a, const Dual<K>& b) {
  Dual<K> r(a.v * b.v);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = a.d[size_t(i)] * b.v + a.v * b.d[size_t(i)];
  return r;
}
template <int K>
Dual<K> operator/(const Dual<K>& a, const Dual<K>& b) {
  Dual<K> r(a.v / b.v);
  const double ib = 1.0 / b.v;
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = (a.d[size_t(i)] - r.v * b.d[size_t(i)]) * ib;
  return r;
}
// Mixed with plain doubles (both orders).
template <int K>
Dual<K> operator+(const Dual<K>& a, double b) { return a + Dual<K>(b); }
template <int K>
Dual<K> operator+(double a, const Dual<K>& b) { return Dual<K>(a) + b; }
template <int K>
Dual<K> operator-(const Dual<K>& a, double b) { return a - Dual<K>(b); }
template <int K>
Dual<K> operator-(double a, const Dual<K>& b) { return Dual<K>(a) - b; }
template <int K>
Dual<K> operator*(const Dual<K>& a, double b) {
  Dual<K> r(a.v * b);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = a.d[size_t(i)] * b;
  return r;
}
template <int K>
Dual<K> operator*(double a, const Dual<K>& b) { return b * a; }
template <int K>
Dual<K> operator/(const Dual<K>& a, double b) { return a * (1.0 / b); }
template <int K>
Dual<K> operator/(double a, const Dual<K>& b) { return Dual<K>(a) / b; }

template <int K>
Dual<K> chain(const Dual<K>& a, double fv, double dfv) {
  Dual<K> r(fv);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = dfv * a.d[size_t(i)];
  return r;
}
template <int K>
Dual<K> sin(const Dual<K>& a) {
  return chain<K>(a, std::sin(a.v), std::cos(a.v));
}
template <int K>
Dual<K> cos(const Dual<K>& a) {
  return chain<K>(a, std::cos(a.v), -std::sin(a.v));
}
template <int K>
Dual<K> sqrt(const Dual<K>& a) {
  const double s = std::sqrt(a.v);
  return chain<K>(a, s, 0.5 / s);
}
// atan2(y, x): d = (x dy - y dx) / (x² + y²).
template <int K>
Dual<K> atan2(const Dual<K>& y, const Dual<K>& x) {
  Dual<K> r(std::atan2(y.v, x.v));
  const double q = 1.0 / (x.v * x.v + y.v * y.v);
  for (int i = 0; i < K; ++i) r.d[size_t(i)] = (x.v * y.d[size_t(i)] - y.v * x.d[size_t(i)]) * q;
  return r;
}

}  // namespace detail
}  // namespace geometry
}  // namespace gatedrccb
