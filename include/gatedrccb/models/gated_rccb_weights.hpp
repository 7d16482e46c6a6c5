#pragma once
// A GatedRCCBStereo's weights as a safetensors file (docs/NETWORK.md, "Inference"), PyTorch state_dict names
// (nn/state_dict.hpp), F32 or F64 as the model's T:
//   save_gated_rccb_weights(model, path): every state_dict tensor, with the metadata
//       "format": "pt", "gatedrccb.model": "GatedRCCBStereo",
//       "gatedrccb.architecture": gated_rccb_architecture(model.config)
//     written atomically (temporary file + rename).
//   load_gated_rccb_weights(model, path): refuses, with a message that says so and names the file,
//     - a file whose "gatedrccb.model" is another network;
//     - a file whose "gatedrccb.architecture" differs from the model's (the message lists the keys that differ and
//       both values: build the model from the config saved with the weights);
//     - without that metadata (a file from elsewhere): a state_dict of another network (fewer than half of the
//       model's names), or of another configuration (common names of other shapes);
//     then load_state_dict's strict check lists every missing, unexpected or mis-shaped tensor.
//   gated_rccb_architecture(config): the config's fields that decide which tensors exist and their shapes or
//     meaning ("key=value;..."): modality, backbone, mpvit, feature_channels, encoder_stem, encoder_layers,
//     gated_channels, rccb_channels, groups, candidates, attention_heads, pose_refinement, attention_fusion,
//     csm_norm, fusion_reduction, posenet_hidden, posenet_downsamples, albedo_head. The others (iterations,
//     periods, offset_range, min_disparity, target, full_resolution, resolution_ratio, drop_path_rate) carry no
//     weights and may differ between training and inference (e.g. more iterations at test time).
// The config file beside the weights (<name>.json next to <name>.safetensors) is train/gated_rccb_files.hpp's: it
// needs the run-configuration JSON, a file format this layer does not include.
#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "../io/safetensors.hpp"
#include "../nn/state_dict.hpp"
#include "gated_rccb.hpp"

namespace gatedrccb {
namespace models {

inline constexpr const char* kGatedRCCBModelKey = "gatedrccb.model";
inline constexpr const char* kGatedRCCBArchitectureKey = "gatedrccb.architecture";
inline constexpr const char* kGatedRCCBModelName = "GatedRCCBStereo";

namespace weights_detail {

inline std::vector<std::pair<std::string, std::string>> architecture_fields(const GatedRCCBConfig& c) {
  auto list = [](const std::vector<int64_t>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + std::to_string(v[i]);
    return s;
  };
  auto b = [](bool v) { return std::string(v ? "true" : "false"); };
  const bool mp = c.backbone == BackboneKind::MPViT;
  return {{"modality", to_string(c.modality)},
          {"backbone", to_string(c.backbone)},
          {"mpvit", mp ? c.mpvit : "-"},
          {"feature_channels", std::to_string(c.feature_channels)},
          {"encoder_stem", mp ? "-" : std::to_string(c.encoder_stem)},
          {"encoder_layers", mp ? "-" : list(c.encoder_layers)},
          {"gated_channels", c.uses_gated() ? std::to_string(c.gated_channels) : "-"},
          {"rccb_channels", c.uses_rccb() ? std::to_string(c.rccb_channels) : "-"},
          {"groups", std::to_string(c.groups)},
          {"candidates", std::to_string(c.candidates())},
          {"attention_heads", std::to_string(c.attention_heads)},
          {"pose_refinement", b(c.pose_refinement)},
          {"attention_fusion", b(c.attention_fusion)},
          {"csm_norm", c.cross_spectral() ? to_string(c.csm_norm) : "-"},
          {"fusion_reduction", c.cross_spectral() ? std::to_string(c.fusion_reduction) : "-"},
          {"posenet_hidden", c.pose_refinement ? std::to_string(c.posenet_hidden) : "-"},
          {"posenet_downsamples", c.pose_refinement ? std::to_string(c.posenet_downsamples) : "-"},
          {"albedo_head", b(c.albedo_head)}};
}

inline std::vector<std::pair<std::string, std::string>> parse_architecture(const std::string& s) {
  std::vector<std::pair<std::string, std::string>> out;
  size_t pos = 0;
  while (pos < s.size()) {
    size_t end = s.find(';', pos);
    if (end == std::string::npos) end = s.size();
    const std::string item = s.substr(pos, end - pos);
    const size_t eq = item.find('=');
    out.push_back(eq == std::string::npos ? std::make_pair(item, std::string())
                                          : std::make_pair(item.substr(0, eq), item.substr(eq + 1)));
    pos = end + 1;
  }
  return out;
}

inline const std::string* find_meta(const io::Metadata& m, const std::string& key) {
  for (const auto& kv : m)
    if (kv.first == key) return &kv.second;
  return nullptr;
}

}  // namespace weights_detail

// "modality=stereo-rccb-gated;backbone=mpvit;mpvit=cpu;feature_channels=64;...", "-" for a field that does not
// apply to the config (e.g. the PoseNet's width without pose refinement).
inline std::string gated_rccb_architecture(const GatedRCCBConfig& c) {
  std::string s;
  for (const auto& kv : weights_detail::architecture_fields(c)) s += (s.empty() ? "" : ";") + kv.first + "=" + kv.second;
  return s;
}

template <class T>
void save_gated_rccb_weights(const GatedRCCBStereo<T>& model, const std::string& path) {
  io::save_safetensors<T>(path, model.state_dict(),
                          {{"format", "pt"},
                           {kGatedRCCBModelKey, kGatedRCCBModelName},
                           {kGatedRCCBArchitectureKey, gated_rccb_architecture(model.config)}});
}

template <class T>
void load_gated_rccb_weights(GatedRCCBStereo<T>& model, const std::string& path) {
  const char* op = "load_gated_rccb_weights";
  io::SafetensorsContent<T> file = io::read_safetensors<T>(path, /*allow_nonfinite=*/false);
  const auto mine = model.state_dict();
  if (const std::string* m = weights_detail::find_meta(file.metadata, kGatedRCCBModelKey))
    if (*m != kGatedRCCBModelName)
      fail(op, path, ": the weights of a ", *m, ", not of a ", kGatedRCCBModelName);
  if (const std::string* a = weights_detail::find_meta(file.metadata, kGatedRCCBArchitectureKey)) {
    const std::string want = gated_rccb_architecture(model.config);
    if (*a != want) {
      const auto theirs = weights_detail::parse_architecture(*a);
      std::string diff;
      for (const auto& kv : weights_detail::architecture_fields(model.config)) {
        std::string v = "(absent)";
        for (const auto& t : theirs)
          if (t.first == kv.first) v = t.second;
        if (v != kv.second) diff += (diff.empty() ? "" : ", ") + kv.first + " " + v + " (this model: " + kv.second + ")";
      }
      if (diff.empty()) diff = *a;
      fail(op, path, ": the weights of a GatedRCCBStereo of another configuration: ", diff,
           "; build the model from the config saved with the weights (the .json beside them)");
    }
  }
  int64_t same_name = 0, same_shape = 0;
  std::string first_diff;
  for (const auto& kv : file.tensors)
    for (const auto& m : mine)
      if (m.first == kv.first) {
        ++same_name;
        if (m.second.shape() == kv.second.shape())
          ++same_shape;
        else if (first_diff.empty())
          first_diff = kv.first + " is " + shape_str(kv.second.shape()) + ", this model's " + shape_str(m.second.shape());
        break;
      }
  const int64_t n = int64_t(file.tensors.size()), want = int64_t(mine.size());
  if (same_name * 2 < want) {
    std::string first;
    for (size_t i = 0; i < std::min<size_t>(file.tensors.size(), 3); ++i)
      first += (i ? ", '" : "'") + file.tensors[i].first + "'";
    fail(op, path, ": not a GatedRCCBStereo state_dict of this configuration: only ", same_name, " of its ", n,
         " tensor names are among the model's ", want, " (it starts with ", first.empty() ? std::string("nothing") : first,
         ")");
  }
  if (same_shape < same_name)
    fail(op, path, ": a GatedRCCBStereo state_dict of another configuration: ", same_name - same_shape, " of ",
         same_name, " common tensors differ in shape (", first_diff, "); build the model with the matching config");
  io::load_state_dict(model, file.tensors, /*strict=*/true, path);
}

}  // namespace models
}  // namespace gatedrccb
