#pragma once
// The network step of `gatedrccb infer` on tensors (cmd_infer.cpp reads the files, writes the outputs): a pair of
// C×H×W images in, the H×W disparity at the input size out. Without an eval size the pair is padded to the model's
// multiple by edge replication and the disparity cropped back; with one it is resized bilinearly (align_corners =
// false, as OpenCV) to the eval size, and the disparity resized back and scaled by W_in / W_eval.
#include <string>

#include <gatedrccb/models/crestereo_infer.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/interpolate.hpp>

#include "infer_util.hpp"

namespace gatedrccb_cli::infer {

// `how` receives a short description of the preprocessing ("no padding", "padded to 80x104", "resized to ...").
inline gr::Tensor<float> disparity_at_input_size(gr::models::CREStereo<float>& model, const gr::Tensor<float>& l,
                                                  const gr::Tensor<float>& r, int64_t iters, int64_t passes,
                                                  const EvalSize& eval, std::string* how = nullptr) {
  gr::check(l.defined() && l.dim() == 3 && l.size(0) == 3 && r.defined() && r.shape() == l.shape(), "infer",
            "the pair must be two 3×H×W images of one size, got ", l.defined() ? l.shape() : gr::Shape{}, " and ",
            r.defined() ? r.shape() : gr::Shape{});
  const int64_t h = l.size(1), w = l.size(2);
  gr::Tensor<float> L = gr::unsqueeze(l, 0), R = gr::unsqueeze(r, 0);
  std::string what;
  if (eval.given()) {
    L = gr::interpolate(L, {eval.h, eval.w}, gr::InterpMode::Bilinear, false);
    R = gr::interpolate(R, {eval.h, eval.w}, gr::InterpMode::Bilinear, false);
    what = "resized to " + std::to_string(eval.h) + "x" + std::to_string(eval.w);
  } else {
    L = pad_to_multiple(L), R = pad_to_multiple(R);
    what = L.size(2) == h && L.size(3) == w
               ? "no padding"
               : "padded to " + std::to_string(L.size(2)) + "x" + std::to_string(L.size(3));
  }
  if (how) *how = what;
  const gr::Tensor<float> flow = gr::models::crestereo_infer(model, L, R, iters, passes);
  gr::check(flow.defined() && flow.dim() == 4 && flow.size(0) == 1 && flow.size(1) >= 1 &&
                flow.size(2) == L.size(2) && flow.size(3) == L.size(3),
            "infer", "the network returned ", flow.defined() ? flow.shape() : gr::Shape{}, " for input ", L.shape());
  gr::Tensor<float> d = gr::narrow(flow, 1, 0, 1);  // 1×1×H×W: channel 0 is the disparity
  if (eval.given())
    d = gr::interpolate(d.contiguous(), {h, w}, gr::InterpMode::Bilinear, false) * float(double(w) / double(eval.w));
  return gr::reshape(crop_top_left(d, h, w), {h, w});
}

}  // namespace gatedrccb_cli::infer
