// warp_grid (the CSM registration / reprojection grid): the fused kernel against the composed chain
// pixels_to_grid(project(transform_points(backproject))) measured in the same run, forward and forward+backward
// (gradients for depth and pose), on 1 and 2 threads.
//
//   bench_geometry [out.json]
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/geometry/projection.hpp>
#include <gatedrccb/geometry/se3.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "bench_util.hpp"

namespace gr = gatedrccb;
namespace geo = gatedrccb::geometry;
using TF = gr::Tensor<float>;

int main(int argc, char** argv) {
  bench::Report rep("geometry (float)");
  rep.header();
  const int64_t N = 2, H = 256, W = 512;
  gr::Generator gen(3);
  TF depth = TF::rand({N, 1, H, W}, gen) * 50.0f + 5.0f;
  TF K = TF::from_vector({1, 3, 3}, {600, 0, 256, 0, 600, 128, 0, 0, 1});
  TF xi0 = TF::from_vector({N, 6}, {0.01f, -0.02f, 0.005f, 0.2f, 0.0f, 0.05f, -0.01f, 0.01f, 0.0f, -0.1f, 0.02f, 0.0f});
  const std::string shape = "depth [2,1,256,512]";
  const double bytes = double(N * H * W) * 4 * (1 + 2);  // depth read, grid written
  const int max_threads = gr::get_num_threads();
  for (int thr : {1, std::min(2, max_threads)}) {
    gr::set_num_threads(thr);
    TF T = geo::se3_exp(xi0);
    auto composed = [&](const TF& d, const TF& P) {
      return geo::pixels_to_grid(geo::project(geo::transform_points(P, geo::backproject(d, K)), K), {H, W}, false);
    };
    auto tc = bench::time_it([&] { bench::do_not_optimize(composed(depth, T)); });
    auto tf = bench::time_it([&] { bench::do_not_optimize(geo::warp_grid(depth, K, K, T, {H, W}, false)); });
    rep.add({"warp_grid forward", shape, thr, tf, 0, bytes / (tf.median_ms * 1e6), tc.median_ms / tf.median_ms, "composed chain"});
    auto fb = [&](bool fused) {
      TF d = depth.detach(), xi = xi0.detach();
      d.requires_grad_(true);
      xi.requires_grad_(true);
      TF P = geo::se3_exp(xi);
      TF g = fused ? geo::warp_grid(d, K, K, P, {H, W}, false) : composed(d, P);
      gr::sum(g).backward();
      bench::do_not_optimize(xi.grad());
    };
    auto bc = bench::time_it([&] { fb(false); });
    auto bf = bench::time_it([&] { fb(true); });
    rep.add({"warp_grid forward+backward", shape, thr, bf, 0, 0, bc.median_ms / bf.median_ms, "composed chain"});
  }
  gr::set_num_threads(max_threads);
  if (argc > 1) rep.write_json(argv[1]);
  return 0;
}
