#pragma once
// models::CREStereo<T>: the cascaded recurrent stereo matcher with adaptive group correlation (docs/CRESTEREO.md),
// as an nn::Module whose state_dict names and shapes are the PyTorch port's (94 tensors, 5,432,948 parameters with
// the default config), so its weights load by name.
//
// forward(left, right, iters, flow_init): left and right N×3×H×W, float 0..255 in BGR order, H and W multiples of 4
// (the network's own rule: the positional encoding's H/16 × W/16 must equal the 1/16 feature map, which holds for
// multiples of 4 and fails e.g. for a width of 621; crestereo_infer asks for multiples of 8 as the port's scripts do,
// so that its half-size pass is a multiple of 4). The image is not padded: callers that accept any size pad and crop
// back. The cascade, with I = iters:
//   1/16: I / coarse_divisor iterations from a zero flow, correlation on the self- and cross-attended features with
//         learned offsets; prediction −4·resize(convex_up4(f), 4×).
//   1/8:  as many, starting from −(h8 / h_u)·resize(u, 1/8 size) (u the last 1/16 convex output, the height ratio on
//         both channels); prediction −2·resize(convex_up4(f), 2×).
//   1/4:  I iterations, warp-then-shift correlation without offsets, starting from −(h4 / h_u)·resize(u, 1/4 size),
//         or, when flow_init (a previous positive output N×2×h×w) is given, from −(h4 / h)·resize(flow_init, 1/4
//         size) with the coarse levels skipped; prediction −convex_up4(f).
// Resizes are bilinear with align_corners = true. The minus signs at the hand-overs are the released model's and
// its weights need them. The flow is detached before every iteration, and the iteration counter (which picks the
// search window from config.search_schedule) restarts at every level.
// Training mode returns every prediction (1/16, then 1/8, then 1/4: 2·(I/coarse_divisor) + I of them, for the
// sequence loss); eval mode builds no graph and returns only the last one, N×2×H×W, channel 0 the disparity.
//
// What does not change across iterations is computed once per forward: the offsets, the self- and the cross-attended
// 1/16 features (the port recomputes the cross-attention on every 1/16 iteration; its inputs are constant, so this is
// exact) and each level's right features in the correlation's own layout (prepare_correlation_right). Eval mode
// computes the mask head and the convex upsampling only where an output needs them (the last iteration of each
// level).
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "../core/autograd.hpp"
#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/conv2d.hpp"
#include "../ops/convex_upsample.hpp"
#include "../ops/correlation.hpp"
#include "../ops/interpolate.hpp"
#include "../ops/pool.hpp"
#include "../ops/shape_ops.hpp"
#include "cascade.hpp"
#include "crestereo_config.hpp"
#include "crestereo_encoder.hpp"
#include "crestereo_update.hpp"
#include "loftr.hpp"

namespace gatedrccb {
namespace models {

template <class T>
class CREStereo : public nn::Module<T> {
 public:
  explicit CREStereo(CREStereoConfig cfg = {}, Generator& gen = default_generator())
      : nn::Module<T>("CREStereo"), config((cfg.validate(), std::move(cfg))) {
    const int64_t F = config.feature_channels, K = config.candidates();
    fnet = this->register_module(
        "fnet", std::make_shared<BasicEncoder<T>>(config.stem_channels, config.layer_channels, F, gen));
    update_block = this->register_module(
        "update_block", std::make_shared<BasicUpdateBlock<T>>(config.correlation_channels(), config.hidden_channels(),
                                                              CREStereoConfig::upsample_factor, gen));
    self_att_fn = this->register_module(
        "self_att_fn", std::make_shared<LocalFeatureTransformer<T>>(F, config.attention_heads, "self", gen));
    cross_att_fn = this->register_module(
        "cross_att_fn", std::make_shared<LocalFeatureTransformer<T>>(F, config.attention_heads, "cross", gen));
    conv_offset_16 = this->register_module(
        "conv_offset_16", std::make_shared<nn::Conv2d<T>>(F, 2 * K, 3, 1, 1, 1, 1, true, gen));
    conv_offset_8 =
        this->register_module("conv_offset_8", std::make_shared<nn::Conv2d<T>>(F, 2 * K, 3, 1, 1, 1, 1, true, gen));
  }

  std::vector<Tensor<T>> forward(const Tensor<T>& left, const Tensor<T>& right, int64_t iters = 10,
                                 const Tensor<T>& flow_init = {}) {
    validate(left, right, iters, flow_init);
    const bool training = this->is_training();
    std::unique_ptr<NoGradGuard> no_grad;
    if (!training) no_grad = std::make_unique<NoGradGuard>();
    const int64_t N = left.size(0), hd = config.hidden_channels();

    // Features of both images in one encoder call (instance norm keeps them apart), split back.
    Tensor<T> feats;
    {
      GATEDRCCB_PROFILE("CREStereo.fnet");
      feats = fnet->forward(cat({normalize(left), normalize(right)}, 0));
    }
    Tensor<T> f1 = narrow(feats, 0, 0, N), f2 = narrow(feats, 0, N, N);
    Tensor<T> net = tanh(narrow(f1, 1, 0, hd)), inp = relu(narrow(f1, 1, hd, hd));

    std::vector<Tensor<T>> preds;
    const int64_t h4 = f1.size(2), w4 = f1.size(3);
    const int64_t coarse = iters / config.coarse_divisor;
    Tensor<T> flow;  // the 1/4 level's starting flow
    if (flow_init.defined()) {
      flow = resize(flow_init, h4, w4) * T(-double(h4) / double(flow_init.size(2)));
    } else {
      // 1/8 and 1/16 pyramids (both pooled from 1/4), offsets, context and hidden state of each level.
      Tensor<T> f1_8 = avg_pool2d(f1, 2), f2_8 = avg_pool2d(f2, 2);
      Tensor<T> f1_16 = avg_pool2d(f1, 4), f2_16 = avg_pool2d(f2, 4);
      Tensor<T> off8 = offsets(*conv_offset_8, f1_8), off16 = offsets(*conv_offset_16, f1_16);
      Tensor<T> net8 = avg_pool2d(net, 2), inp8 = avg_pool2d(inp, 2);
      Tensor<T> net16 = avg_pool2d(net, 4), inp16 = avg_pool2d(inp, 4);
      // 1/16: positional encoding, self-attention (once), cross-attention (once: its inputs never change).
      std::pair<Tensor<T>, Tensor<T>> att;
      {
        GATEDRCCB_PROFILE("CREStereo.attention");
        att = attend_pair(*self_att_fn, *cross_att_fn, f1_16, f2_16);
      }

      // 1/16 from a zero flow, then 1/8 from the 1/16 result (u: the convex-upsampled flow of a level's last
      // iteration); predictions −4·resize(u, 4×) and −2·resize(u, 2×).
      // Training keeps every prediction; eval mode computes none of the coarse ones.
      Tensor<T> u = run_level(att.first, prepare_correlation_right(att.second), off16, CorrelationMode::Sample, net16,
                              inp16, Tensor<T>::zeros({N, 2, f1_16.size(2), f1_16.size(3)}), coarse,
                              [&](const Tensor<T>& up) {
                                if (training) preds.push_back(resize(up, 4 * up.size(2), 4 * up.size(3)) * T(-4));
                              });
      const int64_t h8 = f1_8.size(2), w8 = f1_8.size(3);
      Tensor<T> flow8 =
          coarse > 0 ? resize(u, h8, w8) * T(-double(h8) / double(u.size(2))) : Tensor<T>::zeros({N, 2, h8, w8});
      u = run_level(f1_8, prepare_correlation_right(f2_8), off8, CorrelationMode::Sample, net8, inp8, flow8, coarse,
                    [&](const Tensor<T>& up) {
                      if (training) preds.push_back(resize(up, 2 * up.size(2), 2 * up.size(3)) * T(-2));
                    });
      flow = coarse > 0 ? resize(u, h4, w4) * T(-double(h4) / double(u.size(2))) : Tensor<T>::zeros({N, 2, h4, w4});
    }
    // 1/4: warp-then-shift without offsets; predictions −convex_up4(f).
    const Tensor<T> u4 = run_level(f1, prepare_correlation_right(f2), Tensor<T>(), CorrelationMode::WarpThenShift, net,
                                   inp, flow, iters, [&](const Tensor<T>& up) {
                                     if (training) preds.push_back(-up);
                                   });
    if (!training) preds.push_back(-u4);
    return preds;
  }

  // The number of predictions a training-mode forward returns for `iters`.
  int64_t num_predictions(int64_t iters, bool with_flow_init = false) const {
    return with_flow_init ? iters : 2 * (iters / config.coarse_divisor) + iters;
  }

  CREStereoConfig config;
  std::shared_ptr<BasicEncoder<T>> fnet;
  std::shared_ptr<BasicUpdateBlock<T>> update_block;
  std::shared_ptr<LocalFeatureTransformer<T>> self_att_fn, cross_att_fn;
  std::shared_ptr<nn::Conv2d<T>> conv_offset_16, conv_offset_8;

 private:
  void validate(const Tensor<T>& left, const Tensor<T>& right, int64_t iters, const Tensor<T>& flow_init) const {
    const char* op = "CREStereo::forward";
    check(left.defined() && right.defined(), op, "left and right must be defined");
    check(left.dim() == 4 && left.size(1) == 3, op, "left ", left.shape(), " must be N×3×H×W");
    check(right.shape() == left.shape(), op, "right ", right.shape(), " must have left's shape ", left.shape());
    check(left.size(0) > 0, op, "empty batch: left ", left.shape());
    check(left.size(2) >= 16 && left.size(3) >= 16 && left.size(2) % 4 == 0 && left.size(3) % 4 == 0, op, "left ",
          left.shape(), ": H and W must be multiples of 4 and at least 16 (pad the images and crop the output back)");
    check(iters >= 1, op, "iters must be at least 1, got ", iters);
    if (flow_init.defined())
      check(flow_init.dim() == 4 && flow_init.size(0) == left.size(0) && flow_init.size(1) == 2 &&
                flow_init.size(2) > 0 && flow_init.size(3) > 0,
            op, "flow_init ", flow_init.shape(), " must be N×2×h×w with N = ", left.size(0));
  }
  // One level of the cascade (run_cascade_level, cascade.hpp) with CREStereo's correlation: the window by
  // iteration from config.search_schedule, the same left/right features and offsets at every iteration. Returns the
  // convex upsampling of the last iteration's flow; `emit` receives every kept one (all in training mode).
  template <class Emit>
  Tensor<T> run_level(const Tensor<T>& left, const CorrelationRight<T>& right, const Tensor<T>& offsets,
                      CorrelationMode mode, Tensor<T> net, const Tensor<T>& inp, Tensor<T> flow, int64_t n, Emit emit) {
    return run_cascade_level(
        *update_block, this->is_training(), std::move(net), inp, std::move(flow), n,
        [&](int64_t it, const Tensor<T>& f, Tensor<T>&) {
          return group_correlation(left, right, f, offsets, cascade_window(config.search_schedule, it), config.groups,
                                   mode);
        },
        emit, recompute_update);
  }

 public:
  // Training only: recompute each cascade iteration's update block in backward instead of keeping its activations
  // (run_cascade_level's recompute; the trainer's model.recompute_update). Same results, less memory, more time.
  bool recompute_update = false;

 private:
  // 2·(x/255) − 1, in PyTorch's order of operations.
  static Tensor<T> normalize(const Tensor<T>& x) { return (x / T(255)) * T(2) - T(1); }
  static Tensor<T> resize(const Tensor<T>& x, int64_t h, int64_t w) {
    return interpolate(x, Int2{h, w}, InterpMode::Bilinear, /*align_corners=*/true);
  }
  Tensor<T> offsets(nn::Conv2d<T>& conv, const Tensor<T>& x) const {
    return (sigmoid(conv.forward(x)) - T(0.5)) * T(config.offset_range * 2.0);
  }
};

}  // namespace models
}  // namespace gatedrccb
