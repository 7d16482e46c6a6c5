// The program of the engine-core issue, built unchanged against the installed package.
#include <gatedrccb/gatedrccb.hpp>
#include <cstdio>
int main() {
  namespace gr = gatedrccb;
  auto x = gr::Tensor<float>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  x.requires_grad_(true);
  auto y = gr::sum(x * x);
  y.backward();
  const float* g = x.grad().data();
  for (int i = 0; i < 6; ++i)
    if (g[i] != 2.0f * x.data()[i]) { std::puts("wrong gradient"); return 1; }
  std::puts("ok");
  return 0;
}
