// Shared helpers of the Gated-RCCB network tests: a tiny configuration and a batch of random images with a
// consistent calibration (the RCCB camera at `ratio`× the gated resolution, 0.2 m to the right of the gated one).
#pragma once

#include <cmath>
#include <cstring>
#include <memory>
#include <string>

#include <gatedrccb/models/gated_rccb.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/unary.hpp>

namespace grt {

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;
using gr::models::GatedRCCBConfig;
using gr::models::GatedRCCBInputs;
using gr::models::GatedRCCBStereo;

// The cpu preset, shrunk for tests: 32-channel features, RCCB at 2× (s = 2), 1/2/3 iterations (the 1/8 and 1/4
// levels reach a secondary-modality iteration, i = 2).
inline GatedRCCBConfig tiny_config() {
  GatedRCCBConfig c = GatedRCCBConfig::cpu();
  c.feature_channels = 32;
  c.attention_heads = 4;
  c.resolution_ratio = 2;
  c.iterations = {1, 3, 3};
  c.posenet_hidden = 8;
  c.encoder_stem = 8;
  c.encoder_layers = {8, 8, 16};
  return c;
}

// The model's constructor and forward are compiled once, in model_instance.cpp (each test file that instantiated
// them cost ~30 s of CPU at -O1).
std::unique_ptr<GatedRCCBStereo<float>> make_model(const GatedRCCBConfig& c, uint64_t seed);
gr::models::GatedRCCBOutput<float> run_model(GatedRCCBStereo<float>& m, const GatedRCCBInputs<float>& in,
                                            bool unimodal = false);

// Gated hg×wg (5 channels), RCCB (ratio·hg)×(ratio·wg); values in [0, 1].
template <class T = float>
GatedRCCBInputs<T> random_inputs(int64_t n, int64_t hg, int64_t wg, int64_t ratio, uint64_t seed,
                                 int64_t gated_channels = 5) {
  gr::Generator gen(seed);
  using Ten = gr::Tensor<T>;
  GatedRCCBInputs<T> in;
  in.gated_left = Ten::rand({n, gated_channels, hg, wg}, gen);
  in.gated_right = Ten::rand({n, gated_channels, hg, wg}, gen);
  in.rccb_left = Ten::rand({n, 3, ratio * hg, ratio * wg}, gen);
  in.rccb_right = Ten::rand({n, 3, ratio * hg, ratio * wg}, gen);
  const double fg = 0.9 * double(wg);
  in.K_gated = Ten::from_vector({1, 3, 3}, {T(fg), T(0), T(0.5 * (wg - 1)), T(0), T(fg), T(0.5 * (hg - 1)), T(0), T(0), T(1)});
  const double fc = fg * double(ratio);
  in.K_rccb = Ten::from_vector({1, 3, 3}, {T(fc), T(0), T(0.5 * (ratio * wg - 1)), T(0), T(fc),
                                           T(0.5 * (ratio * hg - 1)), T(0), T(0), T(1)});
  // RCCB-left sits 0.2 m to the right of gated-left: p_g = p_c + (0.2, 0, 0).
  in.X_rccb_to_gated = Ten::from_vector({1, 4, 4}, {T(1), T(0), T(0), T(0.2), T(0), T(1), T(0), T(0), T(0), T(0),
                                                    T(1), T(0), T(0), T(0), T(0), T(1)});
  in.baseline_gated = Ten::full({1}, T(0.76));
  in.baseline_rccb = Ten::full({1}, T(0.76));
  in.time_offset = Ten::full({n}, T(0.01));
  return in;
}

template <class T>
bool same_bits(const gr::Tensor<T>& a, const gr::Tensor<T>& b) {
  if (!a.defined() || !b.defined()) return a.defined() == b.defined();
  gr::Tensor<T> x = a.contiguous(), y = b.contiguous();
  return x.shape() == y.shape() && std::memcmp(x.data(), y.data(), size_t(x.numel()) * sizeof(T)) == 0;
}

template <class T>
bool all_finite(const gr::Tensor<T>& a) {
  gr::Tensor<T> x = a.contiguous();
  for (int64_t i = 0; i < x.numel(); ++i)
    if (!std::isfinite(double(x.data()[i]))) return false;
  return true;
}

inline bool has_name(const gr::nn::Module<float>& m, const std::string& prefix) {
  for (auto& p : m.named_parameters())
    if (p.first.rfind(prefix, 0) == 0) return true;
  return false;
}

}  // namespace grt
