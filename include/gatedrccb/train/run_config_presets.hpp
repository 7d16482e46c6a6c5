#pragma once
// The named run configurations (docs/CONFIG.md, "Presets"): `cpu` (= RunConfig{}), `paper`, `crestereo`, and one
// per row of the paper's Table 3 ablation, each derived from `paper` by the row's switch (plus the switches the row
// makes inapplicable). `gatedrccb config --preset NAME` prints one as JSON.
//
//   run_config_presets()                    the names, in the order of docs/CONFIG.md
//   run_config_preset(name)                 the configuration (validated); unknown names throw, listing the names
//   run_config_preset_description(name)     its one-line description
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "run_config.hpp"

namespace gatedrccb::train {

namespace detail {

struct RunPreset {
  const char* name;
  const char* description;
  RunConfig (*make)();
};

// The full model of the paper (GatedRCCBConfig::paper()). The paper's training hyper-parameters are not in
// docs/NETWORK.md; these are the project's choice: AdamW 2e-4, one-cycle over 100k steps, an effective batch of 4 as
// 4 accumulated micro-batches of 1, gated crop 64×128 (192×384 on the RCCB target grid). Sized to train within
// 24 GiB: the paper model's training step at s = 3 needs ~26 GiB for one 256×512 gated frame (bench/gated_rccb.md),
// and batch 4 at 128×256 would need several times that; with more memory raise data.batch and the crop.
inline RunConfig preset_paper() {
  RunConfig c;
  c.model.gated_rccb = models::GatedRCCBConfig::paper();
  c.data.crop = {64, 128};
  c.data.batch = 1;
  c.optimizer.grad_accum_steps = 4;
  c.data.num_workers = 4;
  c.data.prefetch = 2;
  c.optimizer.lr = 2e-4;
  c.optimizer.weight_decay = 1e-5;
  c.schedule.steps = 100000;
  c.schedule.warmup = 1000;
  c.schedule.decay_from = 60000;
  c.intervals = {100, 5000, 5000};
  return c;
}

// A row of the uni-modal baselines: the cross-spectral switches off.
inline RunConfig preset_unimodal(models::Modality m) {
  RunConfig c = preset_paper();
  auto& g = c.model.gated_rccb;
  g.modality = m;
  g.full_resolution = false;
  g.pose_refinement = false;
  g.attention_fusion = false;
  c.losses.cs_training = false;
  return c;
}

inline const std::vector<RunPreset>& run_preset_table() {
  static const std::vector<RunPreset> t = {
      {"cpu",
       "small Gated-RCCB (GatedRCCBConfig::cpu()) for a 2-core CPU: gated crop 64x128 (192x384 RCCB), batch 1, 2000 "
       "steps",
       [] { return RunConfig{}; }},
      {"paper", "the paper's full model (GatedRCCBConfig::paper(), Table 3 'full'): gated crop 64x128, batch 1 x 4 accumulated",
       preset_paper},
      {"crestereo",
       "CREStereo on stereo pairs (CREStereoConfig::cpu_small(), I = 10) with the official recipe at CPU size: "
       "Adam 4e-4, piecewise 2 %/60 %/5 %, crop 128x256",
       [] {
         RunConfig c;
         c.model.name = ModelKind::CREStereo;
         c.model.iters = 10;
         c.data.crop = {128, 256};
         c.data.augment = {true, true, true, true, true};
         c.losses.c1 = 0;
         c.losses.c2 = 0;
         c.losses.c3 = 1;
         c.losses.cs_training = false;
         c.optimizer.name = OptimizerKind::Adam;
         c.optimizer.lr = 4e-4;
         c.optimizer.weight_decay = 0;
         c.optimizer.grad_clip = 0;
         c.schedule.name = ScheduleKind::Piecewise;
         c.schedule.steps = 2000;
         c.schedule.warmup = 40;
         c.schedule.decay_from = 1200;
         c.schedule.final_lr_ratio = 0.05;
         return c;
       }},
      {"no-full-resolution", "paper, Table 3 'w/o full resolution': prediction at the gated resolution (s = 1)",
       [] {
         RunConfig c = preset_paper();
         c.model.gated_rccb.full_resolution = false;
         return c;
       }},
      {"no-cs-training",
       "paper, Table 3 'w/o CS training': no uni-/multi-modal alternation, sparse LiDAR only (c1 = c2 = 0)",
       [] {
         RunConfig c = preset_paper();
         c.losses.cs_training = false;
         c.losses.c1 = 0;
         c.losses.c2 = 0;
         c.losses.lidar = LidarKind::Sparse;
         return c;
       }},
      {"no-pose-refinement", "paper, Table 3 'w/o pose refinement': the calibrated X_c->g only, no PoseNet",
       [] {
         RunConfig c = preset_paper();
         c.model.gated_rccb.pose_refinement = false;
         return c;
       }},
      {"no-attention-fusion", "paper, Table 3 'w/o attention fusion': a 1x1 convolution of the concatenation",
       [] {
         RunConfig c = preset_paper();
         c.model.gated_rccb.attention_fusion = false;
         return c;
       }},
      {"no-mpvit", "paper, Table 3 'w/o MPViT': CREStereo's encoder as both backbones",
       [] {
         RunConfig c = preset_paper();
         c.model.gated_rccb.backbone = models::BackboneKind::CREStereo;
         return c;
       }},
      {"rccb-gated", "paper, Table 3 'RCCB-gated': the unrectified gated-left/RCCB-left pair, no right views",
       [] {
         RunConfig c = preset_paper();
         c.model.gated_rccb.modality = models::Modality::RccbGated;
         return c;
       }},
      {"mono-gated",
       "paper, Table 3 'mono-gated': gated-left alone; cross-spectral switches, CS training and c1 off",
       [] {
         RunConfig c = preset_unimodal(models::Modality::MonoGated);
         c.losses.c1 = 0;  // no second view to reproject
         return c;
       }},
      {"stereo-gated", "uni-modal baseline (Gated Stereo's setting): the gated pair alone, cross-spectral switches off",
       [] { return preset_unimodal(models::Modality::StereoGated); }},
      {"stereo-rccb",
       "uni-modal baseline (CREStereo on RCCB): the RCCB pair alone, target rccb-left, no albedo head (c2 = 0)",
       [] {
         RunConfig c = preset_unimodal(models::Modality::StereoRccb);
         c.model.gated_rccb.target = models::Camera::RccbLeft;
         c.model.gated_rccb.albedo_head = false;
         c.losses.c2 = 0;
         return c;
       }},
  };
  return t;
}

inline const RunPreset& find_run_preset(const std::string& name) {
  for (const auto& p : run_preset_table())
    if (name == p.name) return p;
  std::string list;
  for (const auto& p : run_preset_table()) list += (list.empty() ? "" : ", ") + std::string(p.name);
  fail("run_config_preset", "unknown preset '", name, "' (presets: ", list, ")");
}

}  // namespace detail

inline std::vector<std::string> run_config_presets() {
  std::vector<std::string> r;
  for (const auto& p : detail::run_preset_table()) r.emplace_back(p.name);
  return r;
}

inline RunConfig run_config_preset(const std::string& name) {
  RunConfig c = detail::find_run_preset(name).make();
  c.validate("preset " + name);
  return c;
}

inline std::string run_config_preset_description(const std::string& name) {
  return detail::find_run_preset(name).description;
}

}  // namespace gatedrccb::train
