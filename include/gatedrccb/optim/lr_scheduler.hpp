#pragma once
// Learning-rate schedulers with torch.optim.lr_scheduler's semantics (PyTorch 1.13, Python): constructing a
// scheduler performs PyTorch's initial step (last_epoch -1 -> 0, lr = the schedule at 0); each step() advances
// last_epoch by one and writes the schedule's value at last_epoch into the optimizer. Call it after
// optimizer.step(), as in PyTorch. (The C++ frontend's StepLR decays one step later than Python's; this follows
// Python.)
//   StepLR:     lr = previous lr · γ when last_epoch > 0 and last_epoch % step_size == 0 (chainable form, as
//               Python's get_lr; equals base_lr · γ^⌊last_epoch / step_size⌋ up to rounding).
//   LambdaLR:   lr = base_lr · λ(last_epoch).
//   OneCycleLR: Smith & Topin's 1cycle policy; see below.
// Checked against torch 1.13: the lr (and momentum/β1) sequences of StepLR, two-phase cos OneCycleLR with SGD and
// three-phase linear OneCycleLR with Adam are identical to the last bit.
#include <cmath>
#include <cstdint>
#include <functional>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "optimizer.hpp"

namespace gatedrccb::optim {

class LRScheduler {
 public:
  explicit LRScheduler(OptimizerBase& optimizer) : opt_(optimizer), base_lr_(optimizer.lr()) {}
  virtual ~LRScheduler() = default;
  LRScheduler(const LRScheduler&) = delete;
  LRScheduler& operator=(const LRScheduler&) = delete;

  void step() {
    ++last_epoch_;
    apply();
  }
  int64_t last_epoch() const { return last_epoch_; }
  double get_last_lr() const { return last_lr_; }
  double base_lr() const { return base_lr_; }
  // Resuming: set the epoch counter (as PyTorch's scheduler state_dict does) and re-apply the schedule there.
  void set_last_epoch(int64_t e) {
    last_epoch_ = e;
    apply();
  }

 protected:
  // The schedule's learning rate at last_epoch_ (may read opt_.lr() for chainable forms).
  virtual double compute_lr() = 0;
  void initial_step() {
    last_epoch_ = 0;
    apply();
  }
  void apply() {
    last_lr_ = compute_lr();
    opt_.set_lr(last_lr_);
  }

  OptimizerBase& opt_;
  double base_lr_;
  int64_t last_epoch_ = -1;
  double last_lr_ = 0;
};

class StepLR : public LRScheduler {
 public:
  StepLR(OptimizerBase& optimizer, int64_t step_size, double gamma = 0.1)
      : LRScheduler(optimizer), step_size_(step_size), gamma_(gamma) {
    check(step_size > 0, "StepLR", "step_size must be positive, got ", step_size);
    initial_step();
  }

 protected:
  double compute_lr() override {
    if (last_epoch_ == 0 || last_epoch_ % step_size_ != 0) return opt_.lr();
    return opt_.lr() * gamma_;
  }

 private:
  int64_t step_size_;
  double gamma_;
};

class LambdaLR : public LRScheduler {
 public:
  LambdaLR(OptimizerBase& optimizer, std::function<double(int64_t)> lr_lambda)
      : LRScheduler(optimizer), fn_(std::move(lr_lambda)) {
    check(bool(fn_), "LambdaLR", "lr_lambda is empty");
    initial_step();
  }

 protected:
  double compute_lr() override { return base_lr_ * fn_(last_epoch_); }

 private:
  std::function<double(int64_t)> fn_;
};

enum class AnnealStrategy { Cos, Linear };

// OneCycleLR (PyTorch's defaults): the lr rises from max_lr/div_factor to max_lr over the first pct_start of
// total_steps, then falls to (max_lr/div_factor)/final_div_factor; the momentum (SGD's momentum, Adam's β1) moves
// the opposite way between max_momentum and base_momentum. Phase k runs from the previous phase's end_step to its
// own: phase 1 ends at pct_start·total_steps − 1, the last at total_steps − 1 (three_phase: a middle phase back to
// the initial lr ending at 2·pct_start·total_steps − 2, then down to the minimum with momentum held at its max).
// Within a phase pct = (step − start) / (end − start); cos annealing is end + (start − end)/2·(cos(π·pct) + 1),
// linear (end − start)·pct + start. Stepping past total_steps throws, as PyTorch does.
class OneCycleLR : public LRScheduler {
 public:
  OneCycleLR(OptimizerBase& optimizer, double max_lr, int64_t total_steps, double pct_start = 0.3,
             AnnealStrategy anneal_strategy = AnnealStrategy::Cos, bool cycle_momentum = true,
             double base_momentum = 0.85, double max_momentum = 0.95, double div_factor = 25.0,
             double final_div_factor = 1e4, bool three_phase = false)
      : LRScheduler(optimizer),
        total_steps_(total_steps),
        anneal_(anneal_strategy),
        cycle_momentum_(cycle_momentum) {
    check(total_steps > 0, "OneCycleLR", "expected a positive total_steps, got ", total_steps);
    check(pct_start >= 0 && pct_start <= 1, "OneCycleLR", "expected pct_start in [0, 1], got ", pct_start);
    const double initial_lr = max_lr / div_factor, min_lr = initial_lr / final_div_factor;
    const double n = double(total_steps);
    if (three_phase)
      phases_ = {{pct_start * n - 1, initial_lr, max_lr, max_momentum, base_momentum},
                 {2 * pct_start * n - 2, max_lr, initial_lr, base_momentum, max_momentum},
                 {n - 1, initial_lr, min_lr, max_momentum, max_momentum}};
    else
      phases_ = {{pct_start * n - 1, initial_lr, max_lr, max_momentum, base_momentum},
                 {n - 1, max_lr, min_lr, base_momentum, max_momentum}};
    base_lr_ = initial_lr;
    if (cycle_momentum_) opt_.set_cycled_momentum(max_momentum);
    initial_step();
  }

  int64_t total_steps() const { return total_steps_; }

 protected:
  double compute_lr() override {
    const int64_t s = last_epoch_;
    if (s > total_steps_)
      fail("OneCycleLR", "tried to step ", s + 1, " times; the specified number of total steps is ", total_steps_);  // PyTorch counts the initial step
    double start = 0, lr = 0, mom = 0;
    for (size_t i = 0; i < phases_.size(); ++i) {
      const Phase& ph = phases_[i];
      if (double(s) <= ph.end_step || i + 1 == phases_.size()) {
        const double pct = (double(s) - start) / (ph.end_step - start);
        lr = anneal(ph.start_lr, ph.end_lr, pct);
        mom = anneal(ph.start_momentum, ph.end_momentum, pct);
        break;
      }
      start = ph.end_step;
    }
    if (cycle_momentum_) opt_.set_cycled_momentum(mom);
    return lr;
  }

 private:
  struct Phase {
    double end_step, start_lr, end_lr, start_momentum, end_momentum;
  };
  double anneal(double a, double b, double pct) const {
    if (anneal_ == AnnealStrategy::Linear) return (b - a) * pct + a;
    const double cos_out = std::cos(3.141592653589793 * pct) + 1;
    return b + (a - b) / 2.0 * cos_out;
  }

  int64_t total_steps_;
  AnnealStrategy anneal_;
  bool cycle_momentum_;
  std::vector<Phase> phases_;
};

}  // namespace gatedrccb::optim
