#pragma once
// pad(input, {left, right, top, bottom}, mode, value): torch.nn.functional.pad over the last two dims (or, with two
// pads {left, right}, over the last dim only). Every leading dim is a batch of independent planes.
//   Constant:  negative pads crop (as PyTorch); the new border holds `value`.
//   Replicate: the edge row/column is repeated; pads must be >= 0 and the padded dim non-empty.
//   Reflect:   mirror without repeating the edge (x[-1] = x[1]); pads must be >= 0 and < the dim's size.
// Backward: Constant is a pure gather (each input element has at most one output); Replicate and Reflect fold
// several outputs onto one input, which is done per plane, serially inside the plane and planes in parallel, so
// the sums do not depend on the thread count.
#include <vector>

#include "kernels.hpp"

namespace gatedrccb {

enum class PadMode { Constant, Replicate, Reflect };

namespace detail {

inline const char* pad_mode_name(PadMode m) {
  switch (m) {
    case PadMode::Constant: return "constant";
    case PadMode::Replicate: return "replicate";
    case PadMode::Reflect: return "reflect";
  }
  return "?";
}

// Source index along one dim for output index o (input index = o - before), or -1 for a constant border.
inline int64_t pad_source(int64_t o, int64_t before, int64_t size, PadMode mode) {
  int64_t i = o - before;
  if (i >= 0 && i < size) return i;
  switch (mode) {
    case PadMode::Constant: return -1;
    case PadMode::Replicate: return i < 0 ? 0 : size - 1;
    case PadMode::Reflect: {
      // Pads are < size, so one reflection suffices.
      if (i < 0) return -i;
      return 2 * (size - 1) - i;
    }
  }
  return -1;
}

}  // namespace detail

// pads: {left, right} or {left, right, top, bottom}; input of dim >= 1 (>= 2 with four pads).
template <class T>
Tensor<T> pad(const Tensor<T>& input, std::vector<int64_t> pads, PadMode mode = PadMode::Constant,
              type_identity_t<T> value = 0) {
  const Shape& is = input.shape();
  const int64_t nd = input.dim();
  check(pads.size() == 2 || pads.size() == 4, "pad", "expects 2 or 4 pads (left, right[, top, bottom]), got ",
        pads.size(), " for input ", is);
  const bool two_d = pads.size() == 4;
  check(nd >= (two_d ? 2 : 1), "pad", "input ", is, " has too few dims for ", pads.size(), " pads");
  const int64_t W = is[size_t(nd - 1)], H = two_d ? is[size_t(nd - 2)] : 1;
  const int64_t left = pads[0], right = pads[1], top = two_d ? pads[2] : 0, bottom = two_d ? pads[3] : 0;
  Shape pshape{left, right, top, bottom};
  if (!two_d) pshape.resize(2);
  if (mode != PadMode::Constant) {
    for (int64_t p : pads)
      check(p >= 0, "pad", detail::pad_mode_name(mode), " padding needs non-negative pads, got ", pshape, " for input ",
            is);
    check(W > 0 && H > 0, "pad", detail::pad_mode_name(mode), " padding of an empty plane: input ", is);
  }
  if (mode == PadMode::Reflect)
    check(left < W && right < W && top < H && bottom < H, "pad",
          "reflect padding needs each pad < the padded dim's size, got pads ", pshape, " for input ", is);
  const int64_t Ho = H + top + bottom, Wo = W + left + right;
  check(Ho >= 0 && Wo >= 0, "pad", "pads ", pshape, " crop more than input ", is, " holds");
  Shape os = is;
  os[size_t(nd - 1)] = Wo;
  if (two_d) os[size_t(nd - 2)] = Ho;
  const int64_t planes = shape_numel(Shape(is.begin(), is.end() - (two_d ? 2 : 1)));

  // Source index tables along each dim (shared by all planes).
  std::vector<int64_t> sy(size_t(std::max<int64_t>(Ho, 0))), sx(size_t(std::max<int64_t>(Wo, 0)));
  for (int64_t o = 0; o < Ho; ++o) sy[size_t(o)] = detail::pad_source(o, top, H, mode);
  for (int64_t o = 0; o < Wo; ++o) sx[size_t(o)] = detail::pad_source(o, left, W, mode);

  Tensor<T> out = Tensor<T>::empty(os);
  {
    const Tensor<T> x = input.detached_contiguous();
    const T* src = x.data();
    T* dst = out.data();
    const T v = value;
    parallel_for(0, planes * Ho, grain_for(Wo), [&](int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r) {
        const int64_t pl = r / Ho, oy = r % Ho;
        T* o = dst + r * Wo;
        const int64_t iy = sy[size_t(oy)];
        if (iy < 0) {
          for (int64_t ox = 0; ox < Wo; ++ox) o[ox] = v;
          continue;
        }
        const T* s = src + (pl * H + iy) * W;
        for (int64_t ox = 0; ox < Wo; ++ox) {
          const int64_t ix = sx[size_t(ox)];
          o[ox] = ix < 0 ? v : s[ix];
        }
      }
    });
  }

  if (autograd::should_record<T>({&input})) {
    autograd::record<T>(out, "pad", {input},
                        [is, H, W, Ho, Wo, planes, sy, sx](const Tensor<T>& g, const std::vector<bool>&) {
                          const Tensor<T> gc = g.detached_contiguous();
                          const T* gp = gc.data();
                          Tensor<T> gi = Tensor<T>::zeros(is);
                          T* d = gi.data();
                          // One plane per block: a plane's folds are summed serially in output order.
                          parallel_for(0, planes, 1, [&](int64_t p0, int64_t p1) {
                            for (int64_t pl = p0; pl < p1; ++pl)
                              for (int64_t oy = 0; oy < Ho; ++oy) {
                                const int64_t iy = sy[size_t(oy)];
                                if (iy < 0) continue;
                                const T* gr = gp + (pl * Ho + oy) * Wo;
                                T* dr = d + (pl * H + iy) * W;
                                for (int64_t ox = 0; ox < Wo; ++ox) {
                                  const int64_t ix = sx[size_t(ox)];
                                  if (ix >= 0) dr[ix] += gr[ox];
                                }
                              }
                          });
                          return std::vector<Tensor<T>>{gi};
                        });
  }
  return out;
}

}  // namespace gatedrccb
