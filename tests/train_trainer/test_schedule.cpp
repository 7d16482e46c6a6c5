// The trainer's learning-rate schedules (include/gatedrccb/train/optim_setup.hpp), hand-computed: piecewise
// (CREStereo's: warm-up from final_lr_ratio, constant, linear decay to final_lr_ratio), constant (warm-up from 0)
// and onecycle through make_scheduler (PyTorch's OneCycleLR starts at max_lr / 25).
#include <doctest/doctest.h>

#include <vector>

#include <gatedrccb/train/optim_setup.hpp>
#include <gatedrccb/train/run_config.hpp>

namespace gr = gatedrccb;
namespace tr = gatedrccb::train;

TEST_CASE("schedule_factor: piecewise warms up from final_lr_ratio, holds, decays to it; constant warms up from 0") {
  tr::ScheduleConfig p{tr::ScheduleKind::Piecewise, 100, 10, 60, 0.05};
  CHECK(tr::schedule_factor(p, 0) == doctest::Approx(0.05));
  CHECK(tr::schedule_factor(p, 5) == doctest::Approx(0.525));
  CHECK(tr::schedule_factor(p, 10) == doctest::Approx(1.0));
  CHECK(tr::schedule_factor(p, 60) == doctest::Approx(1.0));
  CHECK(tr::schedule_factor(p, 80) == doctest::Approx(0.525));
  CHECK(tr::schedule_factor(p, 100) == doctest::Approx(0.05));
  CHECK(tr::schedule_factor(p, 150) == doctest::Approx(0.05));
  tr::ScheduleConfig c{tr::ScheduleKind::Constant, 100, 4, 60, 0.05};
  CHECK(tr::schedule_factor(c, 0) == 0.0);
  CHECK(tr::schedule_factor(c, 2) == doctest::Approx(0.5));
  CHECK(tr::schedule_factor(c, 4) == 1.0);
  CHECK(tr::schedule_factor(c, 99) == 1.0);
}

TEST_CASE("make_scheduler: the optimizer's learning rate follows the schedule step by step") {
  tr::RunConfig cfg;
  cfg.optimizer.name = tr::OptimizerKind::Adam;
  cfg.optimizer.lr = 1e-3;
  std::vector<gr::Tensor<float>> params{gr::Tensor<float>::zeros({2}).requires_grad_()};
  for (auto kind : {tr::ScheduleKind::Piecewise, tr::ScheduleKind::OneCycle}) {
    cfg.schedule = {kind, 100, 10, 60, 0.05};
    auto opt = tr::make_optimizer<float>(cfg.optimizer, params);
    auto sched = tr::make_scheduler(cfg, *opt);
    if (kind == tr::ScheduleKind::Piecewise) {
      CHECK(opt->lr() == doctest::Approx(5e-5));
      for (int i = 0; i < 5; ++i) sched->step();
      CHECK(opt->lr() == doctest::Approx(5.25e-4));
    } else {
      CHECK(opt->lr() == doctest::Approx(1e-3 / 25));  // OneCycleLR's initial lr = max_lr / div_factor
      for (int i = 0; i < 9; ++i) sched->step();
      CHECK(opt->lr() == doctest::Approx(1e-3));  // the peak at step pct_start · steps − 1, as PyTorch
    }
  }
}
