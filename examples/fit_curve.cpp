// fit_curve: the engine end to end in ~60 lines. A two-layer perceptron learns y = sin(3x)·exp(-x²) from noisy
// samples with Adam; the loss is printed as it falls. Everything a training loop needs: parameters that require
// grad, a forward pass from functional ops, backward(), an optimizer step, a fixed seed.
//   fit_curve [steps=600] [threads=2]
#include <cstdio>
#include <cstdlib>
#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/creation.hpp>
#include <gatedrccb/ops/matmul.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>
#include <gatedrccb/ops/unary.hpp>
#include <gatedrccb/optim/adam.hpp>

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

int main(int argc, char** argv) {
  const int steps = argc > 1 ? std::atoi(argv[1]) : 600;
  gr::set_num_threads(argc > 2 ? std::atoi(argv[2]) : 2);
  gr::Generator gen(2024);

  // Data: 256 points in [-2, 2] with a little noise. x: 256×1, y: 256×1.
  const int64_t n = 256, hidden = 32;
  TF x = gr::reshape(gr::linspace<float>(-2, 2, n), {n, 1});
  TF y = gr::sin(x * 3.0) * gr::exp(-(x * x)) + TF::randn({n, 1}, gen) * 0.02;

  // Parameters (PyTorch's nn.Linear layout: weight out×in), initialised small.
  TF w1 = (TF::randn({hidden, 1}, gen) * 1.0).requires_grad_();
  TF b1 = (TF::randn({hidden}, gen) * 0.5).requires_grad_();
  TF w2 = (TF::randn({1, hidden}, gen) * (1.0 / 6)).requires_grad_();
  TF b2 = TF::zeros({1}).requires_grad_();
  gr::optim::Adam<float> opt({w1, b1, w2, b2}, gr::optim::AdamOptions(0.02));

  float first = 0, last = 0;
  for (int step = 0; step <= steps; ++step) {
    TF h = gr::tanh(gr::linear(x, w1, b1));  // 256×32
    TF pred = gr::linear(h, w2, b2);         // 256×1
    TF loss = gr::mean((pred - y) * (pred - y));
    opt.zero_grad();
    loss.backward();
    opt.step();
    last = loss.item();
    if (step == 0) first = last;
    if (step % (steps / 10 > 0 ? steps / 10 : 1) == 0) std::printf("step %4d  mse %.6f\n", step, double(last));
  }
  std::printf("mse fell from %.6f to %.6f (%.1f%% of the start)\n", double(first), double(last),
              100.0 * double(last) / double(first));
  return last < first ? 0 : 1;
}
