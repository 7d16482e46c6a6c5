#pragma once
// models::CREStereoConfig: the knobs of the CREStereo stereo matcher a user changes (docs/CRESTEREO.md). The defaults
// are the released model (5,432,948 parameters, the PyTorch port's state_dict names and shapes); cpu_small() is a
// narrower variant for training on a CPU.
//
// Every width of the update block follows from feature_channels (F): hidden = context = F/2 = h, and the motion
// encoder is convc1 2h, convc2 1.5h, convf1 h, convf2 h/2, fusion h − 2 (so that with the 2 flow channels the
// motion feature is h wide), the GRU's gates read h + 2h channels, and the flow and mask heads are 2h wide. With
// F = 256 these are the released 256, 192, 128, 64, 126, 384 and 256.
#include <cstdint>
#include <vector>

#include "../core/error.hpp"
#include "../ops/correlation.hpp"

namespace gatedrccb {
namespace models {

// A cascade's search schedule (CREStereoConfig, GatedRCCBConfig): not empty, every window with odd positive sides,
// a positive dilation and the first window's candidate count. Throws gatedrccb::Error naming `op`.
inline void validate_search_schedule(const std::vector<CorrelationWindow>& schedule, const char* op) {
  check(!schedule.empty(), op, "search_schedule is empty");
  const int64_t k = schedule[0].rows * schedule[0].cols;
  for (const auto& w : schedule) {
    check(w.rows > 0 && w.cols > 0 && w.rows % 2 == 1 && w.cols % 2 == 1 && w.dilation > 0, op, "window ", w.rows,
          "x", w.cols, " (dilation ", w.dilation, ") must have odd positive sides and a positive dilation");
    check(w.rows * w.cols == k, op, "every window needs the same candidate count: ", w.rows, "x", w.cols, " has ",
          w.rows * w.cols, ", the first has ", k);
  }
}

struct CREStereoConfig {
  // Feature encoder (fnet): the stem's width, then layer1, layer2 (the stride-2 stage) and layer3.
  int64_t stem_channels = 64;
  std::vector<int64_t> layer_channels{64, 96, 128};
  // Width of the encoder's output F1/F2: the matching feature, split in half into hidden state and context.
  int64_t feature_channels = 256;
  // Adaptive group correlation: channel groups, and the search window of iteration i within a level,
  // search_schedule[i % size] (the released schedule alternates 1×9 and 3×3, starting with 1×9). Every window must
  // have the same number of candidates K: the update block reads groups·K correlation channels and the offset
  // convolutions predict 2K offsets, shared by all windows.
  int64_t groups = 4;
  std::vector<CorrelationWindow> search_schedule{{1, 9, 1}, {3, 3, 1}};
  // Learned offsets lie in (−offset_range, +offset_range) pixels of their level.
  double offset_range = 1.0;
  // Heads of the self- and cross-attention at 1/16 (feature_channels / heads per head).
  int64_t attention_heads = 8;
  // With `iters` = I per forward, the 1/16 and the 1/8 level each run I / coarse_divisor iterations and 1/4 runs I.
  int64_t coarse_divisor = 2;
  // The convex upsampling factor of the mask head (masks of 9·f² channels); the released model uses 4 at every
  // level, and the level hand-overs below assume it.
  static constexpr int64_t upsample_factor = 4;

  int64_t hidden_channels() const { return feature_channels / 2; }
  int64_t candidates() const { return search_schedule.empty() ? 0 : search_schedule[0].rows * search_schedule[0].cols; }
  int64_t correlation_channels() const { return groups * candidates(); }

  // A narrower model for CPU training: half the widths, 4 heads of 32 (see docs/CRESTEREO.md for its size).
  static CREStereoConfig cpu_small() {
    CREStereoConfig c;
    c.stem_channels = 32;
    c.layer_channels = {32, 48, 64};
    c.feature_channels = 128;
    c.attention_heads = 4;
    return c;
  }

  // Throws gatedrccb::Error naming the first inconsistent knob.
  void validate() const {
    const char* op = "CREStereoConfig";
    check(stem_channels > 0, op, "stem_channels must be positive, got ", stem_channels);
    check(layer_channels.size() == 3, op, "layer_channels needs 3 widths (layer1..3), got ", layer_channels.size());
    for (int64_t c : layer_channels) check(c > 0, op, "layer_channels must be positive, got ", c);
    check(feature_channels >= 8 && feature_channels % 2 == 0, op, "feature_channels must be even and >= 8, got ",
          feature_channels);
    check(hidden_channels() % 2 == 0, op, "feature_channels/2 = ", hidden_channels(), " must be even");
    check(groups > 0 && feature_channels % groups == 0, op, "groups=", groups, " must divide feature_channels=",
          feature_channels);
    check(attention_heads > 0 && feature_channels % attention_heads == 0, op, "attention_heads=", attention_heads,
          " must divide feature_channels=", feature_channels);
    validate_search_schedule(search_schedule, op);
    check(offset_range > 0, op, "offset_range must be positive, got ", offset_range);
    check(coarse_divisor > 0, op, "coarse_divisor must be positive, got ", coarse_divisor);
  }
};

}  // namespace models
}  // namespace gatedrccb
