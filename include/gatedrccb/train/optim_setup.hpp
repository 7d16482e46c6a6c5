#pragma once
// The optimizer and learning-rate schedule of a run (docs/TRAINING.md, "Optimizer and schedule"):
//   make_optimizer(cfg.optimizer, params) -> AdamW / Adam (betas, eps, weight_decay) or SGD (momentum,
//     weight_decay), at lr = the peak learning rate;
//   make_scheduler(cfg, optimizer) -> the schedule over cfg.schedule.steps optimizer steps:
//     onecycle:  optim::OneCycleLR(lr, steps, pct_start = warmup / steps), cos annealing, PyTorch's defaults
//                (div_factor 25, final_div_factor 1e4, the momentum / β1 cycled between 0.85 and 0.95);
//     piecewise: LambdaLR with λ(s) = m + (1 − m)·s / warmup for s < warmup (m = final_lr_ratio), 1 up to
//                decay_from, then linear to m at `steps` (CREStereo's recipe: its warm-up starts at m, not 0);
//     constant:  LambdaLR with the linear warm-up, then 1.
//   schedule_factor(cfg.schedule, s): that λ (piecewise and constant).
// Resuming sets the scheduler's epoch to the step (LRScheduler::set_last_epoch), which recomputes the same values.
#include <algorithm>
#include <memory>
#include <vector>

#include "../core/error.hpp"
#include "../optim/adam.hpp"
#include "../optim/adamw.hpp"
#include "../optim/lr_scheduler.hpp"
#include "../optim/sgd.hpp"
#include "run_config.hpp"

namespace gatedrccb::train {

template <class T>
std::unique_ptr<optim::Optimizer<T>> make_optimizer(const OptimizerConfig& o, std::vector<Tensor<T>> params) {
  switch (o.name) {
    case OptimizerKind::AdamW: {
      optim::AdamWOptions a(o.lr);
      a.betas(std::make_tuple(o.betas[0], o.betas[1])).eps(o.eps).weight_decay(o.weight_decay);
      return std::make_unique<optim::AdamW<T>>(std::move(params), a);
    }
    case OptimizerKind::Adam: {
      optim::AdamOptions a(o.lr);
      a.betas(std::make_tuple(o.betas[0], o.betas[1])).eps(o.eps).weight_decay(o.weight_decay);
      return std::make_unique<optim::Adam<T>>(std::move(params), a);
    }
    case OptimizerKind::SGD: {
      optim::SGDOptions s(o.lr);
      s.momentum(o.momentum).weight_decay(o.weight_decay);
      return std::make_unique<optim::SGD<T>>(std::move(params), s);
    }
  }
  fail("make_optimizer", "unknown optimizer");
}

inline double schedule_factor(const ScheduleConfig& s, int64_t step) {
  const double t = double(step);
  if (s.warmup > 0 && step < s.warmup) {
    // CREStereo's warm-up starts at m = final_lr_ratio of the base rate (never at 0: a first step at lr 0 is lost).
    const double m = s.name == ScheduleKind::Piecewise ? s.final_lr_ratio : 0.0;
    return m + (1.0 - m) * t / double(s.warmup);
  }
  if (s.name == ScheduleKind::Constant || step <= s.decay_from) return 1.0;
  const double span = double(std::max<int64_t>(1, s.steps - s.decay_from));
  const double f = std::min(1.0, (t - double(s.decay_from)) / span);
  return 1.0 + (s.final_lr_ratio - 1.0) * f;
}

inline std::unique_ptr<optim::LRScheduler> make_scheduler(const RunConfig& cfg, optim::OptimizerBase& opt) {
  const ScheduleConfig& s = cfg.schedule;
  if (s.name == ScheduleKind::OneCycle)
    return std::make_unique<optim::OneCycleLR>(opt, cfg.optimizer.lr, s.steps, double(s.warmup) / double(s.steps));
  return std::make_unique<optim::LambdaLR>(opt, [s](int64_t e) { return schedule_factor(s, e); });
}

}  // namespace gatedrccb::train
