#pragma once
// optim::AdamW: Adam with decoupled weight decay (Loshchilov & Hutter), torch.optim.AdamW's update (PyTorch 1.13):
// p = p·(1 − lr·wd) first, then the Adam step of adam.hpp without the L2 term. Weight decay defaults to 1e-2.
#include "adam.hpp"

namespace gatedrccb::optim {

// Adam's options with AdamW's default weight decay. The setters (inherited) return AdamOptions&, which AdamW takes:
// `AdamWOptions(lr).betas({b1, b2})` keeps the 1e-2 unless weight_decay(..) sets another.
struct AdamWOptions : AdamOptions {
  explicit AdamWOptions(double lr = 1e-3) : AdamOptions(lr, 1e-2) {}
};

template <class T>
class AdamW : public detail::AdamBase<T, true> {
 public:
  AdamW(std::vector<Tensor<T>> params, AdamOptions options = AdamWOptions())
      : detail::AdamBase<T, true>(std::move(params), options, "AdamW") {}
};

}  // namespace gatedrccb::optim
