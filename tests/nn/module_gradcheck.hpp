#pragma once
// Gradient check of a module's parameters: a random cotangent c, f = <forward(inputs), c>, central differences of f
// for every element of every parameter (perturbed in place), against what backward accumulated (each parameter's
// gradient pre-filled with random values, so the check proves backward adds).
#include "gradcheck.hpp"

#include <gatedrccb/nn/module.hpp>

namespace module_gradcheck {

using TD = gatedrccb::Tensor<double>;

inline bool check_parameters(gatedrccb::nn::Module<double>& m, const std::function<TD()>& f,
                             gradcheck::Tol tol = {}, uint64_t seed = 77) {
  gatedrccb::Generator gen(seed);
  auto params = m.named_parameters();
  REQUIRE_MESSAGE(!params.empty(), "module has no parameters");
  std::vector<TD> prefill;
  for (auto& p : params) {
    prefill.push_back(TD::randn(p.second.shape(), gen));
    p.second.set_grad(prefill.back());
  }
  TD y = f();
  TD cot = TD::randn(y.shape(), gen);
  y.backward(cot);
  bool ok = true;
  gatedrccb::NoGradGuard ng;
  for (size_t i = 0; i < params.size(); ++i) {
    TD p = params[i].second;
    TD g = p.grad();
    REQUIRE_MESSAGE(g.defined(), params[i].first << " got no gradient");
    auto gv = g.to_vector(), pv = prefill[i].to_vector();
    double* d = p.data();
    for (int64_t k = 0; k < p.numel(); ++k) {
      const double orig = d[k];
      d[k] = orig + tol.eps;
      const double fp = gradcheck::dot(f(), cot);
      d[k] = orig - tol.eps;
      const double fm = gradcheck::dot(f(), cot);
      d[k] = orig;
      const double num = (fp - fm) / (2 * tol.eps);
      const double ana = gv[size_t(k)] - pv[size_t(k)];
      if (!(std::abs(ana - num) <= tol.atol + tol.rtol * std::abs(num))) {
        ok = false;
        FAIL_CHECK(params[i].first << " element " << k << ": backward " << ana << " vs central difference " << num);
        break;
      }
    }
  }
  return ok;
}

}  // namespace module_gradcheck
