#pragma once
// One level of CREStereo's recurrent cascade (docs/CRESTEREO.md, "Cascade"), shared by models::CREStereo and
// models::GatedRCCBStereo (docs/NETWORK.md): what changes between the two models is only where each iteration's
// correlation comes from (and, for the Gated-RCCB network, that the context may be refreshed by the cross-spectral
// matching every R iterations), so that is a callback and the loop is written once.
//
//   run_cascade_level(update_block, training, net, inp, flow, n, correlate, emit, recompute = false)
//     for it in [0, n):  flow ← detach(flow)
//                        corr ← correlate(it, flow, inp)     (may replace inp, the context, before it is read)
//                        (net, mask, Δ) ← update_block(net, inp, corr, flow, mask wanted)
//                        flow ← flow + Δ
//                        up ← convex_upsample(flow, mask, 4); emit(up)       (where the prediction is kept)
//   With recompute (training only), each iteration's update block, flow step and upsampling run under
//   ops/checkpoint.hpp: the graph keeps each iteration's inputs (net, inp, corr, flow) instead of the update block's
//   activations and the upsampling's mask, and recomputes them in backward (docs/TRAINING.md, "Memory").
//   Returns the upsampling of the last iteration (undefined when n = 0). A prediction is kept at every iteration in
//   training mode and only at the last one in eval mode (the mask head and the upsampling, the costliest part of an
//   iteration at 1/4, are skipped elsewhere).
//   cascade_window(schedule, it): the search window of iteration `it` within a level, schedule[it % size].
#include <vector>

#include "../ops/checkpoint.hpp"
#include "../ops/convex_upsample.hpp"
#include "../ops/correlation.hpp"
#include "crestereo_config.hpp"
#include "crestereo_update.hpp"

namespace gatedrccb {
namespace models {

inline CorrelationWindow cascade_window(const std::vector<CorrelationWindow>& schedule, int64_t it) {
  check(!schedule.empty(), "cascade_window", "the search schedule is empty");
  return schedule[size_t(it % int64_t(schedule.size()))];
}

template <class T, class Correlate, class Emit>
Tensor<T> run_cascade_level(BasicUpdateBlock<T>& update_block, bool training, Tensor<T> net, Tensor<T> inp,
                            Tensor<T> flow, int64_t n, Correlate&& correlate, Emit&& emit, bool recompute = false) {
  Tensor<T> up;
  for (int64_t it = 0; it < n; ++it) {
    const bool need_up = training || it + 1 == n;
    flow = flow.detach();
    Tensor<T> corr = correlate(it, flow, inp);
    // One iteration after the correlation: the update block, the flow step and the upsampling of its prediction.
    auto step = [&update_block, need_up](const std::vector<Tensor<T>>& x) {
      auto [n2, mask, delta] = update_block.forward(x[0], x[1], x[2], x[3], need_up);
      Tensor<T> f = x[3] + delta;
      if (!need_up) return std::vector<Tensor<T>>{n2, f};
      return std::vector<Tensor<T>>{n2, f, convex_upsample(f, mask, CREStereoConfig::upsample_factor)};
    };
    // recompute: keep only the iteration's inputs and recompute its graph in backward (ops/checkpoint.hpp).
    const std::vector<Tensor<T>> o =
        recompute && training && is_grad_enabled()
            ? checkpoint<T>(step, {net, inp, corr, flow}, update_block.parameters())
            : step({net, inp, corr, flow});
    net = o[0];
    flow = o[1];
    if (need_up) {
      up = o[2];
      emit(up);
    }
  }
  return up;
}

}  // namespace models
}  // namespace gatedrccb
