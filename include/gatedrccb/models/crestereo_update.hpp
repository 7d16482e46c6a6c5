#pragma once
// CREStereo's update block, one instance shared by all levels (docs/CRESTEREO.md "Update block"). Widths from the
// hidden width h (the released h = 128):
//   BasicMotionEncoder: corr → convc1 1×1 (2h) → ReLU → convc2 3×3 (3h/2) → ReLU; flow → convf1 7×7 (h) → ReLU →
//     convf2 3×3 (h/2) → ReLU; conv 3×3 on concat[corr path, flow path] → h − 2 → ReLU; output concat[that, flow]
//     (h channels).
//   SepConvGRU (RAFT's separable ConvGRU): a horizontal pass with 1×5 gates then a vertical one with 5×1 gates;
//     each z = σ(conv_z[h‖x]), r = σ(conv_r[h‖x]), q = tanh(conv_q[(r⊙h)‖x]), h = (1 − z)⊙h + z⊙q.
//   FlowHead: 3×3 (2h) → ReLU → 3×3 (2): Δflow, both channels.
//   mask: 3×3 (2h) → ReLU → 1×1 (9·f²), scaled by 0.25.
// forward(net, inp, corr, flow) returns (net', mask, Δflow); the mask (the heaviest head at full size) is computed
// only when asked for, since an eval-mode cascade upsamples only its last flow per level.
#include <memory>
#include <tuple>

#include "../nn/activation.hpp"
#include "../nn/container.hpp"
#include "../nn/conv.hpp"
#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/shape_ops.hpp"

namespace gatedrccb {
namespace models {

template <class T>
class BasicMotionEncoder : public nn::Module<T> {
 public:
  BasicMotionEncoder(int64_t corr_channels, int64_t hidden, Generator& gen = default_generator())
      : nn::Module<T>("BasicMotionEncoder") {
    auto conv = [&](const char* name, int64_t in, int64_t out, Int2 k, Int2 pad) {
      return this->register_module(name, std::make_shared<nn::Conv2d<T>>(in, out, k, 1, pad, 1, 1, true, gen));
    };
    convc1 = conv("convc1", corr_channels, 2 * hidden, 1, 0);
    convc2 = conv("convc2", 2 * hidden, 3 * hidden / 2, 3, 1);
    convf1 = conv("convf1", 2, hidden, 7, 3);
    convf2 = conv("convf2", hidden, hidden / 2, 3, 1);
    this->conv = conv("conv", 3 * hidden / 2 + hidden / 2, hidden - 2, 3, 1);
  }
  Tensor<T> forward(const Tensor<T>& flow, const Tensor<T>& corr) {
    Tensor<T> c = relu(convc2->forward(relu(convc1->forward(corr))));
    Tensor<T> f = relu(convf2->forward(relu(convf1->forward(flow))));
    return cat({relu(conv->forward(cat({c, f}, 1))), flow}, 1);
  }

  std::shared_ptr<nn::Conv2d<T>> convc1, convc2, convf1, convf2, conv;
};

template <class T>
class SepConvGRU : public nn::Module<T> {
 public:
  SepConvGRU(int64_t hidden, int64_t input, Generator& gen = default_generator()) : nn::Module<T>("SepConvGRU") {
    auto conv = [&](const char* name, Int2 k, Int2 pad) {
      return this->register_module(name,
                                   std::make_shared<nn::Conv2d<T>>(hidden + input, hidden, k, 1, pad, 1, 1, true, gen));
    };
    const Int2 k1{1, 5}, p1{0, 2}, k2{5, 1}, p2{2, 0};
    convz1 = conv("convz1", k1, p1);
    convr1 = conv("convr1", k1, p1);
    convq1 = conv("convq1", k1, p1);
    convz2 = conv("convz2", k2, p2);
    convr2 = conv("convr2", k2, p2);
    convq2 = conv("convq2", k2, p2);
  }
  Tensor<T> forward(Tensor<T> h, const Tensor<T>& x) {
    h = pass(h, x, *convz1, *convr1, *convq1);
    return pass(h, x, *convz2, *convr2, *convq2);
  }

  std::shared_ptr<nn::Conv2d<T>> convz1, convr1, convq1, convz2, convr2, convq2;

 private:
  static Tensor<T> pass(const Tensor<T>& h, const Tensor<T>& x, nn::Conv2d<T>& cz, nn::Conv2d<T>& cr,
                        nn::Conv2d<T>& cq) {
    Tensor<T> hx = cat({h, x}, 1);
    Tensor<T> z = sigmoid(cz.forward(hx));
    Tensor<T> r = sigmoid(cr.forward(hx));
    Tensor<T> q = tanh(cq.forward(cat({r * h, x}, 1)));
    return (T(1) - z) * h + z * q;
  }
};

template <class T>
class FlowHead : public nn::Module<T> {
 public:
  FlowHead(int64_t in, int64_t mid, Generator& gen = default_generator()) : nn::Module<T>("FlowHead") {
    conv1 = this->register_module("conv1", std::make_shared<nn::Conv2d<T>>(in, mid, 3, 1, 1, 1, 1, true, gen));
    conv2 = this->register_module("conv2", std::make_shared<nn::Conv2d<T>>(mid, 2, 3, 1, 1, 1, 1, true, gen));
  }
  Tensor<T> forward(const Tensor<T>& x) override { return conv2->forward(relu(conv1->forward(x))); }

  std::shared_ptr<nn::Conv2d<T>> conv1, conv2;
};

template <class T>
class BasicUpdateBlock : public nn::Module<T> {
 public:
  BasicUpdateBlock(int64_t corr_channels, int64_t hidden, int64_t factor, Generator& gen = default_generator())
      : nn::Module<T>("BasicUpdateBlock") {
    encoder = this->register_module("encoder", std::make_shared<BasicMotionEncoder<T>>(corr_channels, hidden, gen));
    gru = this->register_module("gru", std::make_shared<SepConvGRU<T>>(hidden, 2 * hidden, gen));
    flow_head = this->register_module("flow_head", std::make_shared<FlowHead<T>>(hidden, 2 * hidden, gen));
    mask = this->register_module(
        "mask", std::make_shared<nn::Sequential<T>>(std::initializer_list<nn::ModulePtr<T>>{
                    std::make_shared<nn::Conv2d<T>>(hidden, 2 * hidden, 3, 1, 1, 1, 1, true, gen),
                    std::make_shared<nn::ReLU<T>>(),
                    std::make_shared<nn::Conv2d<T>>(2 * hidden, 9 * factor * factor, 1, 1, 0, 1, 1, true, gen)}));
  }
  // Returns (net', mask or undefined when !want_mask, Δflow).
  std::tuple<Tensor<T>, Tensor<T>, Tensor<T>> forward(const Tensor<T>& net, const Tensor<T>& inp,
                                                      const Tensor<T>& corr, const Tensor<T>& flow,
                                                      bool want_mask = true) {
    GATEDRCCB_PROFILE("CREStereo.update_block");
    Tensor<T> motion = encoder->forward(flow, corr);
    Tensor<T> h = gru->forward(net, cat({inp, motion}, 1));
    Tensor<T> delta = flow_head->forward(h);
    Tensor<T> m = want_mask ? mask->forward(h) * T(0.25) : Tensor<T>();
    return {h, m, delta};
  }

  std::shared_ptr<BasicMotionEncoder<T>> encoder;
  std::shared_ptr<SepConvGRU<T>> gru;
  std::shared_ptr<FlowHead<T>> flow_head;
  std::shared_ptr<nn::Sequential<T>> mask;
};

}  // namespace models
}  // namespace gatedrccb
