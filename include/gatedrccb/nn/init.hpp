#pragma once
// Parameter initialisers as torch.nn.init, writing in place into a tensor's data (no graph). Every draw comes from
// a Generator (the default one when none is passed), so initialisation is reproducible from a seed.
//   kaiming_uniform_(w, a): U(-b, b), b = gain·sqrt(3 / fan_in), gain = sqrt(2 / (1 + a²)); with a = sqrt(5)
//   (PyTorch's default for Conv2d and Linear weights) b = 1 / sqrt(fan_in).
//   xavier_uniform_(w, gain = 1): U(-b, b), b = gain·sqrt(6 / (fan_in + fan_out)).
//   kaiming_normal_(w, a, fan_out): N(0, std²), std = gain / sqrt(fan), fan = fan_out or fan_in (CREStereo's encoder
//   uses fan_out with ReLU's gain sqrt(2)).
// fan_in = size(1)·receptive field, fan_out = size(0)·receptive field, receptive field = product of dims from 2 on.
// Each write bumps the tensor's version, so a graph that saved the old values refuses to backward through them.
#include <cmath>
#include <utility>

#include "../core/tensor.hpp"

namespace gatedrccb {
namespace nn {
namespace init {

template <class T>
std::pair<int64_t, int64_t> calculate_fan_in_and_fan_out(const Tensor<T>& w) {
  if (w.dim() < 2)
    fail("calculate_fan_in_and_fan_out", "fan in and fan out can not be computed for a tensor of shape ", w.shape(),
         " (fewer than 2 dims)");
  int64_t rf = 1;
  for (int64_t d = 2; d < w.dim(); ++d) rf *= w.size(d);
  return {w.size(1) * rf, w.size(0) * rf};
}

template <class T>
Tensor<T>& uniform_(Tensor<T>& t, double lo, double hi, Generator& gen = default_generator()) {
  gen.fill_uniform<T>(t.data(), t.numel(), T(lo), T(hi));
  t.bump_version();
  return t;
}
template <class T>
Tensor<T>& normal_(Tensor<T>& t, double mean = 0, double std = 1, Generator& gen = default_generator()) {
  gen.fill_normal<T>(t.data(), t.numel(), T(mean), T(std));
  t.bump_version();
  return t;
}
template <class T>
Tensor<T>& constant_(Tensor<T>& t, double v) {
  std::fill_n(t.data(), t.numel(), T(v));
  t.bump_version();
  return t;
}
template <class T>
Tensor<T>& zeros_(Tensor<T>& t) {
  return constant_(t, 0.0);
}
template <class T>
Tensor<T>& ones_(Tensor<T>& t) {
  return constant_(t, 1.0);
}

template <class T>
Tensor<T>& kaiming_uniform_(Tensor<T>& w, double a = 0, Generator& gen = default_generator()) {
  const int64_t fan_in = calculate_fan_in_and_fan_out(w).first;
  if (fan_in == 0) return w;  // PyTorch warns and leaves a zero-element tensor alone
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  const double bound = gain * std::sqrt(3.0 / double(fan_in));
  return uniform_(w, -bound, bound, gen);
}

template <class T>
Tensor<T>& xavier_uniform_(Tensor<T>& w, double gain = 1, Generator& gen = default_generator()) {
  const auto f = calculate_fan_in_and_fan_out(w);
  const double bound = gain * std::sqrt(6.0 / double(f.first + f.second));
  return uniform_(w, -bound, bound, gen);
}

template <class T>
Tensor<T>& kaiming_normal_(Tensor<T>& w, double a = 0, bool fan_out = false, Generator& gen = default_generator()) {
  const auto f = calculate_fan_in_and_fan_out(w);
  const int64_t fan = fan_out ? f.second : f.first;
  if (fan == 0) return w;
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  return normal_(w, 0.0, gain / std::sqrt(double(fan)), gen);
}

// PyTorch's default for Conv2d / Linear: kaiming_uniform_(w, a = sqrt(5)) then, if there is a bias,
// U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for it (weight drawn first).
template <class T>
void reset_conv_linear(Tensor<T>& w, Tensor<T>& b, Generator& gen) {
  kaiming_uniform_(w, std::sqrt(5.0), gen);
  if (b.defined()) {
    const int64_t fan_in = calculate_fan_in_and_fan_out(w).first;
    const double bound = fan_in > 0 ? 1.0 / std::sqrt(double(fan_in)) : 0.0;
    uniform_(b, -bound, bound, gen);
  }
}

}  // namespace init
}  // namespace nn
}  // namespace gatedrccb
