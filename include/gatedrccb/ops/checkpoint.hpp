#pragma once
// Gradient checkpointing (activation recomputation, as torch.utils.checkpoint): trade compute for memory.
//   checkpoint(fn, inputs, params = {}) -> outputs
// runs fn(inputs) without recording a graph and records one node in its place, which keeps only `inputs`. In
// backward the node runs fn again on detached copies of the inputs (requiring grad where the node needs their
// gradient) with grad mode on, and back-propagates the outputs' gradients through that fresh graph: the inputs'
// gradients come back through the node, the gradients of the parameters fn reads accumulate into their .grad
// directly (so the graph fn builds lives only during its own backward, one checkpoint at a time).
//
// `params`: the trainable tensors fn reads besides `inputs` (a module's parameters). They make the node record when
// no input requires grad, and so that the node's output requires grad; they get no gradient through the node.
//
// fn must be deterministic and free of side effects: it runs twice, so randomness (dropout) or state updates
// (batch norm's running statistics in training mode) would differ between the two runs or happen twice. The
// gradients equal those of the plain graph up to the order in which they are summed into a parameter's .grad (the
// recomputed graph's backward runs when the outer backward reaches the node), deterministic for any thread count.
// Errors: gatedrccb::Error "checkpoint: ..." (fn returned no outputs, or a different count or shapes the second
// time); backward throws, naming checkpoint, when an input or a parameter was written in place after the forward.
#include <functional>
#include <vector>

#include "../core/autograd.hpp"
#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "arithmetic.hpp"
#include "reduce.hpp"

namespace gatedrccb {

namespace autograd {
// RAII: graph recording on (this thread) while it lives; the counterpart of NoGradGuard, for checkpoint's backward.
class EnableGradGuard {
 public:
  EnableGradGuard() : prev_(grad_mode_flag()) { grad_mode_flag() = true; }
  ~EnableGradGuard() { grad_mode_flag() = prev_; }
  EnableGradGuard(const EnableGradGuard&) = delete;
  EnableGradGuard& operator=(const EnableGradGuard&) = delete;

 private:
  bool prev_;
};
}  // namespace autograd

template <class T>
using CheckpointFn = std::function<std::vector<Tensor<T>>(const std::vector<Tensor<T>>&)>;

template <class T>
std::vector<Tensor<T>> checkpoint(const CheckpointFn<T>& fn, const std::vector<Tensor<T>>& inputs,
                                  const std::vector<Tensor<T>>& params = {}) {
  const char* op = "checkpoint";
  std::vector<Tensor<T>> all = inputs;
  all.insert(all.end(), params.begin(), params.end());
  bool any = false;
  for (const auto& t : all) any = any || (t.defined() && t.requires_grad());
  if (!is_grad_enabled() || !any) return fn(inputs);
  std::vector<Tensor<T>> outs;
  {
    NoGradGuard no_grad;
    outs = fn(inputs);
  }
  check(!outs.empty(), op, "fn returned no outputs");
  std::vector<Shape> shapes;
  for (const auto& o : outs) {
    check(o.defined(), op, "fn returned an undefined output");
    shapes.push_back(o.shape());
  }
  // The node keeps the inputs (detached: their own graphs are the node's edges, not part of what it saves).
  std::vector<Tensor<T>> saved;
  for (const auto& x : inputs) saved.push_back(x.defined() ? x.detach() : x);
  const size_t n_in = inputs.size(), n_all = all.size();
  autograd::record_multi<T>(
      outs, op, all,
      [fn, saved, shapes, n_in, n_all](const std::vector<Tensor<T>>& gs, const std::vector<bool>& needs) {
        std::vector<Tensor<T>> xs;
        xs.reserve(saved.size());
        for (size_t i = 0; i < saved.size(); ++i) {
          Tensor<T> x = saved[i];
          if (x.defined() && needs[i]) {
            x = saved[i].detach();
            x.requires_grad_(true);
          }
          xs.push_back(x);
        }
        std::vector<Tensor<T>> grads(n_all);
        {
          autograd::EnableGradGuard grad_on;
          const std::vector<Tensor<T>> re = fn(xs);
          check(re.size() == shapes.size(), "checkpoint", "fn returned ", re.size(), " outputs when recomputed, ",
                shapes.size(), " the first time");
          // Back-propagate Σ_k <re_k, g_k> (the gradients as constants) through the recomputed graph.
          Tensor<T> total;
          for (size_t k = 0; k < re.size(); ++k) {
            check(re[k].shape() == shapes[k], "checkpoint", "output ", k, " has shape ", re[k].shape(),
                  " when recomputed, ", shapes[k], " the first time");
            if (!gs[k].defined() || !re[k].requires_grad()) continue;
            Tensor<T> term = sum(re[k] * gs[k].detach());
            total = total.defined() ? total + term : term;
          }
          if (total.defined()) total.backward();
        }
        for (size_t i = 0; i < n_in; ++i)
          if (xs[i].defined() && needs[i] && xs[i].requires_grad()) grads[i] = xs[i].grad();
        return grads;
      });
  // fn reruns on the inputs and parameters as they are at backward: one written in place meanwhile (an optimizer
  // step, a running statistic) would give other values, so backward checks their versions as every op's does.
  for (const auto& t : all) autograd::save_versions<T>(outs[0], {t});
  return outs;
}

}  // namespace gatedrccb
