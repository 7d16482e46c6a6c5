#pragma once
// models::MPViTConfig: the shape of an MPViT backbone (docs/MPVIT.md, "The backbone in the library"). Four stages;
// per stage a width C_s, a number of encoder layers L_s and of paths P_s; one MLP ratio and one head count for all
// stages (as every public configuration). The presets are the public mpvit_tiny / mpvit_xsmall / mpvit_small /
// mpvit_base (their parameter counts are checked by tests/models_mpvit) and `cpu`, this project's narrow variant for
// training on a 2-core CPU:
//   widths 32, 48, 64, 96; layers 1, 1, 2, 1; paths 2, 2, 2, 2; MLP ratio 2; 8 heads (head dims 4, 6, 8, 12):
//   499,232 parameters without the classifier, 11 % of tiny's backbone (704,784 with the public 3-path stages 2-4).
// The stem is 3×3 convs in_channels → C1/2 → C1; the stage outputs at strides 4, 8, 16, 32 have the widths
// [C2, C3, C4, C4] (out_channels()). Drop-path rates rise linearly from 0 to drop_path_rate over the sum(L) blocks
// (torch.linspace in float32, as the public dpr_generator) and are sliced per stage.
#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"

namespace gatedrccb {
namespace models {

struct MPViTConfig {
  std::string name = "mpvit_tiny";
  std::array<int64_t, 4> embed_dims{64, 96, 176, 216};
  std::array<int64_t, 4> num_layers{1, 2, 4, 1};
  std::array<int64_t, 4> num_paths{2, 3, 3, 3};
  int64_t mlp_ratio = 2;
  int64_t num_heads = 8;
  // CRPE (window, head count) groups, in channel order; the head counts must sum to num_heads. The public code fixes
  // {3: 2, 5: 3, 7: 3}.
  std::vector<std::pair<int64_t, int64_t>> crpe_windows{{3, 2}, {5, 3}, {7, 3}};
  double drop_path_rate = 0;
  int64_t in_channels = 3;  // the gated camera gives 5, RCCB 3
  // The classification head `cls_head.cls` (global average pool, Linear C4 → num_classes); off for dense features.
  bool classifier = false;
  int64_t num_classes = 1000;

  static MPViTConfig tiny() { return {}; }
  static MPViTConfig xsmall() {
    MPViTConfig c;
    c.name = "mpvit_xsmall";
    c.embed_dims = {64, 128, 192, 256};
    c.mlp_ratio = 4;
    return c;
  }
  static MPViTConfig small() {
    MPViTConfig c;
    c.name = "mpvit_small";
    c.embed_dims = {64, 128, 216, 288};
    c.num_layers = {1, 3, 6, 3};
    c.mlp_ratio = 4;
    return c;
  }
  static MPViTConfig base() {
    MPViTConfig c;
    c.name = "mpvit_base";
    c.embed_dims = {128, 224, 368, 480};
    c.num_layers = {1, 3, 8, 3};
    c.mlp_ratio = 4;
    return c;
  }
  static MPViTConfig cpu() {
    MPViTConfig c;
    c.name = "mpvit_cpu";
    c.embed_dims = {32, 48, 64, 96};
    c.num_layers = {1, 1, 2, 1};
    c.num_paths = {2, 2, 2, 2};
    c.mlp_ratio = 2;
    return c;
  }

  // Widths of the four stage outputs (strides 4, 8, 16, 32): [C2, C3, C4, C4].
  std::array<int64_t, 4> out_channels() const {
    return {embed_dims[1], embed_dims[2], embed_dims[3], embed_dims[3]};
  }

  // The drop-path rate of every block, per stage: torch.linspace(0, drop_path_rate, sum(L)) in float32 (start + i·step
  // for the first half, end − (n−1−i)·step for the second), sliced by num_layers.
  std::vector<std::vector<double>> drop_path_rates() const {
    int64_t n = 0;
    for (int64_t l : num_layers) n += l;
    std::vector<double> all;
    const float end = float(drop_path_rate);
    if (n == 1) all.push_back(0.0);
    if (n > 1) {
      const float step = end / float(n - 1);
      for (int64_t i = 0; i < n; ++i)
        all.push_back(double(i < n / 2 ? step * float(i) : end - step * float(n - 1 - i)));
    }
    std::vector<std::vector<double>> out;
    size_t cur = 0;
    for (int64_t l : num_layers) {
      out.emplace_back(all.begin() + std::ptrdiff_t(cur), all.begin() + std::ptrdiff_t(cur + size_t(l)));
      cur += size_t(l);
    }
    return out;
  }

  // Throws gatedrccb::Error ("MPViTConfig: ...") naming the first bad knob and its value.
  void validate() const {
    const char* op = "MPViTConfig";
    check(num_heads > 0, op, name, ": num_heads must be positive, got ", num_heads);
    for (int s = 0; s < 4; ++s) {
      check(embed_dims[size_t(s)] > 0 && embed_dims[size_t(s)] % num_heads == 0, op, name, ": embed_dims[", s,
            "]=", embed_dims[size_t(s)], " must be a positive multiple of num_heads=", num_heads);
      check(num_layers[size_t(s)] >= 1, op, name, ": num_layers[", s, "]=", num_layers[size_t(s)], " must be >= 1");
      check(num_paths[size_t(s)] >= 1, op, name, ": num_paths[", s, "]=", num_paths[size_t(s)], " must be >= 1");
    }
    check(embed_dims[0] % 2 == 0, op, name, ": embed_dims[0]=", embed_dims[0], " must be even (the stem's width is ",
          "embed_dims[0]/2)");
    check(mlp_ratio >= 1, op, name, ": mlp_ratio must be >= 1, got ", mlp_ratio);
    check(!crpe_windows.empty(), op, name, ": crpe_windows is empty");
    int64_t heads = 0;
    for (auto& w : crpe_windows) {
      check(w.first > 0 && w.first % 2 == 1 && w.second > 0, op, name, ": crpe window ", w.first, " with ", w.second,
            " heads: windows must be positive and odd, head counts positive");
      heads += w.second;
    }
    check(heads == num_heads, op, name, ": crpe_windows split ", heads, " heads, num_heads=", num_heads);
    check(drop_path_rate >= 0 && drop_path_rate < 1, op, name, ": drop_path_rate must be in [0, 1), got ",
          drop_path_rate);
    check(in_channels >= 1, op, name, ": in_channels must be >= 1, got ", in_channels);
    check(!classifier || num_classes >= 1, op, name, ": num_classes must be >= 1 with the classifier, got ",
          num_classes);
  }
};

}  // namespace models
}  // namespace gatedrccb
