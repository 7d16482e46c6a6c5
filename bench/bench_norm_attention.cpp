// Norms and attention: the fused kernels (ops/norm.hpp, ops/attention.hpp) against the same math composed from
// basic ops, measured in the same run (the ratio), on 1 and 2 threads, float. Norms report GB/s against the
// ≈ 16 GB/s triad (docs/PERFORMANCE.md): forward moves 2 tensors (read x, write y), forward+backward about 7.
//
//   bench_norm_attention [out.json]
#include <cmath>
#include <cstdio>
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/attention.hpp>
#include <gatedrccb/ops/norm.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>
#include <gatedrccb/ops/unary.hpp>

#include "bench_util.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {
TF composed_batch_norm(const TF& x, const TF& w, const TF& b) {
  const int64_t C = x.size(1);
  TF m = gr::mean(x, std::vector<int64_t>{0, 2, 3}, true);
  TF d = x - m;
  TF var = gr::mean(d * d, std::vector<int64_t>{0, 2, 3}, true);
  return d / gr::sqrt(var + 1e-5f) * gr::reshape(w, {1, C, 1, 1}) + gr::reshape(b, {1, C, 1, 1});
}
TF composed_layer_norm(const TF& x, const TF& w, const TF& b) {
  TF m = gr::mean(x, -1, true);
  TF d = x - m;
  TF var = gr::mean(d * d, -1, true);
  return d / gr::sqrt(var + 1e-5f) * w + b;
}
TF composed_linear_attention(const TF& q, const TF& k, const TF& v) {
  const float S = float(k.size(1));
  TF Q = gr::elu(q) + 1.0f, K = gr::elu(k) + 1.0f;
  TF values = v / S;
  TF KV = gr::sum(gr::unsqueeze(K, 4) * gr::unsqueeze(values, 3), 1);
  TF Z = 1.0f / (gr::sum(Q * gr::unsqueeze(gr::sum(K, 1), 1), 3) + 1e-6f);
  TF num = gr::sum(gr::unsqueeze(Q, 4) * gr::unsqueeze(KV, 1), 3);
  return num * gr::unsqueeze(Z, 3) * S;
}
std::string shp(const gr::Shape& s) { return gr::shape_str(s); }
}  // namespace

int main(int argc, char** argv) {
  bench::Report rep("norms and attention (float)");
  rep.header();
  gr::Generator gen(1);
  const int max_threads = gr::get_num_threads();
  auto gbs = [](double bytes, const bench::Timing& t) { return bytes / (t.median_ms * 1e6); };
  const double budget = 1.5;

  const gr::Shape img_s{1, 64, 128, 256};  // CREStereo encoder width at 1/2 of 256×512 (8 MB)
  TF img = TF::randn(img_s, gen);
  TF w64 = TF::randn({64}, gen), b64 = TF::randn({64}, gen);
  const gr::Shape tok_s{1, 4096, 256};  // LoFTR tokens at 1/16 of 1024×1024 (or 64×64), d_model 256
  TF tok = TF::randn(tok_s, gen);
  TF w256 = TF::randn({256}, gen), b256 = TF::randn({256}, gen);
  // Linear attention: 1/16 of a 512×1024 target grid (32×64 = 2048 tokens), 8 heads × 32.
  const gr::Shape qs{1, 2048, 8, 32};
  TF q = TF::randn(qs, gen), k = TF::randn(qs, gen), v = TF::randn(qs, gen);
  const double n_img = double(img.numel()), n_tok = double(tok.numel());

  for (int thr : {1, std::min(2, max_threads)}) {
    gr::set_num_threads(thr);
    // ---- batch norm, training ----
    auto ref = bench::time_it([&] { bench::do_not_optimize(composed_batch_norm(img, w64, b64)); }, 9, budget);
    auto t = bench::time_it([&] { bench::do_not_optimize(gr::batch_norm(img, TF(), TF(), w64, b64, true)); }, 9, budget);
    rep.add({"batch_norm train fwd", shp(img_s), thr, t, 0, gbs(8 * n_img, t), ref.median_ms / t.median_ms, "composed ops"});
    {
      TF xi = img.detach().clone().requires_grad_(), wi = w64.detach().clone().requires_grad_();
      TF g = TF::randn(img_s, gen);
      auto rb = bench::time_it([&] { composed_batch_norm(xi, wi, b64).backward(g); }, 9, budget);
      auto tb = bench::time_it([&] { gr::batch_norm(xi, TF(), TF(), wi, b64, true).backward(g); }, 9, budget);
      rep.add({"batch_norm train fwd+bwd", shp(img_s), thr, tb, 0, gbs(28 * n_img, tb), rb.median_ms / tb.median_ms, "composed ops"});
    }
    // ---- instance norm / group norm ----
    t = bench::time_it([&] { bench::do_not_optimize(gr::instance_norm(img)); }, 9, budget);
    rep.add({"instance_norm fwd", shp(img_s), thr, t, 0, gbs(8 * n_img, t), 0, ""});
    t = bench::time_it([&] { bench::do_not_optimize(gr::group_norm(img, 8, w64, b64)); }, 9, budget);
    rep.add({"group_norm G=8 fwd", shp(img_s), thr, t, 0, gbs(8 * n_img, t), 0, ""});
    {
      TF xi = img.detach().clone().requires_grad_();
      TF g = TF::randn(img_s, gen);
      auto tb = bench::time_it([&] { gr::instance_norm(xi).backward(g); }, 9, budget);
      rep.add({"instance_norm fwd+bwd", shp(img_s), thr, tb, 0, gbs(28 * n_img, tb), 0, ""});
      TF wi = w64.detach().clone().requires_grad_();
      tb = bench::time_it([&] { gr::group_norm(xi, 8, wi, b64).backward(g); }, 9, budget);
      rep.add({"group_norm G=8 fwd+bwd", shp(img_s), thr, tb, 0, gbs(28 * n_img, tb), 0, ""});
    }
    // ---- layer norm over d_model ----
    ref = bench::time_it([&] { bench::do_not_optimize(composed_layer_norm(tok, w256, b256)); }, 9, budget);
    t = bench::time_it([&] { bench::do_not_optimize(gr::layer_norm(tok, {256}, w256, b256)); }, 9, budget);
    rep.add({"layer_norm fwd", shp(tok_s), thr, t, 0, gbs(8 * n_tok, t), ref.median_ms / t.median_ms, "composed ops"});
    {
      TF xi = tok.detach().clone().requires_grad_(), wi = w256.detach().clone().requires_grad_();
      TF g = TF::randn(tok_s, gen);
      auto rb = bench::time_it([&] { composed_layer_norm(xi, wi, b256).backward(g); }, 9, budget);
      auto tb = bench::time_it([&] { gr::layer_norm(xi, {256}, wi, b256).backward(g); }, 9, budget);
      rep.add({"layer_norm fwd+bwd", shp(tok_s), thr, tb, 0, gbs(28 * n_tok, tb), rb.median_ms / tb.median_ms, "composed ops"});
    }
    // ---- linear attention: FLOPs ≈ 2·N·H·(S + L)·D·Dv for the two products ----
    const double fl = 2.0 * 8 * (2048 + 2048) * 32 * 32;
    ref = bench::time_it([&] { bench::do_not_optimize(composed_linear_attention(q, k, v)); }, 9, budget);
    t = bench::time_it([&] { bench::do_not_optimize(gr::linear_attention(q, k, v)); }, 9, budget);
    rep.add({"linear_attention fwd", shp(qs), thr, t, fl / (t.median_ms * 1e6), 0, ref.median_ms / t.median_ms, "composed ops"});
    {
      TF qi = q.detach().clone().requires_grad_(), ki = k.detach().clone().requires_grad_();
      TF vi = v.detach().clone().requires_grad_();
      TF g = TF::randn(qs, gen);
      auto rb = bench::time_it([&] { composed_linear_attention(qi, ki, vi).backward(g); }, 5, budget);
      auto tb = bench::time_it([&] { gr::linear_attention(qi, ki, vi).backward(g); }, 9, budget);
      rep.add({"linear_attention fwd+bwd", shp(qs), thr, tb, 3 * fl / (tb.median_ms * 1e6), 0, rb.median_ms / tb.median_ms, "composed ops"});
    }
    // ---- softmax attention on the same tokens (N×H×L×E layout) for comparison ----
    {
      const gr::Shape ss{1, 8, 2048, 32};
      TF sq = gr::reshape(q, ss), sk = gr::reshape(k, ss), sv = gr::reshape(v, ss);
      const double sfl = 2.0 * 2 * 8 * 2048.0 * 2048 * 32;
      t = bench::time_it([&] { bench::do_not_optimize(gr::scaled_dot_product_attention(sq, sk, sv)); }, 5, budget);
      rep.add({"scaled_dot_product_attention fwd", shp(ss), thr, t, sfl / (t.median_ms * 1e6), 0, 0, ""});
    }
  }
  if (argc > 1) rep.write_json(argv[1]);
  return 0;
}
