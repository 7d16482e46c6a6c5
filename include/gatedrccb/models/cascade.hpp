#pragma once
// One level of CREStereo's recurrent cascade (docs/CRESTEREO.md, "Cascade"), shared by models::CREStereo and
// models::GatedRCCBStereo (docs/NETWORK.md): what changes between the two models is only where each iteration's
// correlation comes from (and, for the Gated-RCCB network, that the context may be refreshed by the cross-spectral
// matching every R iterations), so that is a callback and the loop is written once.
//
//   run_cascade_level(update_block, training, net, inp, flow, n, correlate, emit)
//     for it in [0, n):  flow ← detach(flow)
//                        corr ← correlate(it, flow, inp)     (may replace inp, the context, before it is read)
//                        (net, mask, Δ) ← update_block(net, inp, corr, flow, mask wanted)
//                        flow ← flow + Δ
//                        up ← convex_upsample(flow, mask, 4); emit(up)       (where the prediction is kept)
//   Returns the upsampling of the last iteration (undefined when n = 0). A prediction is kept at every iteration in
//   training mode and only at the last one in eval mode (the mask head and the upsampling, the costliest part of an
//   iteration at 1/4, are skipped elsewhere).
//   cascade_window(schedule, it): the search window of iteration `it` within a level, schedule[it % size].
#include <vector>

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
                            Tensor<T> flow, int64_t n, Correlate&& correlate, Emit&& emit) {
  Tensor<T> up;
  for (int64_t it = 0; it < n; ++it) {
    const bool need_up = training || it + 1 == n;
    flow = flow.detach();
    Tensor<T> corr = correlate(it, flow, inp);
    auto [n2, mask, delta] = update_block.forward(net, inp, corr, flow, need_up);
    net = n2;
    flow = flow + delta;
    if (need_up) {
      up = convex_upsample(flow, mask, CREStereoConfig::upsample_factor);
      emit(up);
    }
  }
  return up;
}

}  // namespace models
}  // namespace gatedrccb
