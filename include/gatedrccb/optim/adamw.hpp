#pragma once
// optim::AdamW: Adam with decoupled weight decay (Loshchilov & Hutter), torch.optim.AdamW's update (PyTorch 1.13):
// p = p·(1 − lr·wd) first, then the Adam step of adam.hpp without the L2 term. Weight decay defaults to 1e-2.
#include "adam.hpp"

namespace gatedrccb::optim {

struct AdamWOptions {
  explicit AdamWOptions(double lr = 1e-3) : lr_(lr) {}
  GATEDRCCB_OPTIM_ARG(double, lr);
  GATEDRCCB_OPTIM_ARG(AdamBetas, betas) = std::make_tuple(0.9, 0.999);
  GATEDRCCB_OPTIM_ARG(double, eps) = 1e-8;
  GATEDRCCB_OPTIM_ARG(double, weight_decay) = 1e-2;
  GATEDRCCB_OPTIM_ARG(bool, amsgrad) = false;
};

template <class T>
class AdamW : public detail::AdamBase<T, AdamWOptions, true> {
 public:
  AdamW(std::vector<Tensor<T>> params, AdamWOptions options = AdamWOptions())
      : detail::AdamBase<T, AdamWOptions, true>(std::move(params), options, "AdamW") {}
};

}  // namespace gatedrccb::optim
