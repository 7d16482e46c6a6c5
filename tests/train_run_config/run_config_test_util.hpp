#pragma once
// Field-by-field equality of run configurations (train/run_config.hpp), shared by the train_run_config and cli_config
// suites. Every field of RunConfig and of both model configs is listed: a field added to a struct but not here is
// not compared, so add it here as well as to train/run_config.hpp's visit_fields.
#include <doctest/doctest.h>

#include <gatedrccb/train/run_config.hpp>

namespace rctest {

namespace io = gatedrccb::io;
namespace train = gatedrccb::train;
namespace models = gatedrccb::models;

inline bool same_windows(const std::vector<gatedrccb::CorrelationWindow>& a,
                         const std::vector<gatedrccb::CorrelationWindow>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].rows != b[i].rows || a[i].cols != b[i].cols || a[i].dilation != b[i].dilation) return false;
  return true;
}

inline void check_same_gated(const models::GatedRCCBConfig& a, const models::GatedRCCBConfig& b) {
  CHECK(a.modality == b.modality);
  CHECK(a.full_resolution == b.full_resolution);
  CHECK(a.pose_refinement == b.pose_refinement);
  CHECK(a.attention_fusion == b.attention_fusion);
  CHECK(a.backbone == b.backbone);
  CHECK(a.target == b.target);
  CHECK(a.resolution_ratio == b.resolution_ratio);
  CHECK(a.gated_channels == b.gated_channels);
  CHECK(a.rccb_channels == b.rccb_channels);
  CHECK(a.mpvit == b.mpvit);
  CHECK(a.feature_channels == b.feature_channels);
  CHECK(a.encoder_stem == b.encoder_stem);
  CHECK(a.encoder_layers == b.encoder_layers);
  CHECK(a.drop_path_rate == b.drop_path_rate);
  CHECK(a.iterations == b.iterations);
  CHECK(a.groups == b.groups);
  CHECK(same_windows(a.search_schedule, b.search_schedule));
  CHECK(a.offset_range == b.offset_range);
  CHECK(a.attention_heads == b.attention_heads);
  CHECK(a.modality_period == b.modality_period);
  CHECK(a.csm_period == b.csm_period);
  CHECK(a.csm_norm == b.csm_norm);
  CHECK(a.fusion_reduction == b.fusion_reduction);
  CHECK(a.posenet_hidden == b.posenet_hidden);
  CHECK(a.posenet_downsamples == b.posenet_downsamples);
  CHECK(a.min_disparity == b.min_disparity);
  CHECK(a.albedo_head == b.albedo_head);
}

inline void check_same_crestereo(const models::CREStereoConfig& a, const models::CREStereoConfig& b) {
  CHECK(a.stem_channels == b.stem_channels);
  CHECK(a.layer_channels == b.layer_channels);
  CHECK(a.feature_channels == b.feature_channels);
  CHECK(a.groups == b.groups);
  CHECK(same_windows(a.search_schedule, b.search_schedule));
  CHECK(a.offset_range == b.offset_range);
  CHECK(a.attention_heads == b.attention_heads);
  CHECK(a.coarse_divisor == b.coarse_divisor);
}

// The model section compares the chosen model only (the other is neither written nor read).
inline void check_same(const train::RunConfig& a, const train::RunConfig& b) {
  REQUIRE(a.model.name == b.model.name);
  if (a.model.name == train::ModelKind::GatedRCCB) {
    check_same_gated(a.model.gated_rccb, b.model.gated_rccb);
  } else {
    check_same_crestereo(a.model.crestereo, b.model.crestereo);
    CHECK(a.model.iters == b.model.iters);
  }
  CHECK(a.data.split == b.data.split);
  CHECK(a.data.val_split == b.data.val_split);
  CHECK(a.data.crop == b.data.crop);
  CHECK(a.data.batch == b.data.batch);
  CHECK(a.data.num_workers == b.data.num_workers);
  CHECK(a.data.prefetch == b.data.prefetch);
  CHECK(a.data.augment.flip == b.data.augment.flip);
  CHECK(a.data.augment.photometric == b.data.augment.photometric);
  CHECK(a.data.augment.scale == b.data.augment.scale);
  CHECK(a.data.augment.right_shift == b.data.augment.right_shift);
  CHECK(a.data.augment.occlusion == b.data.augment.occlusion);
  CHECK(a.losses.c1 == b.losses.c1);
  CHECK(a.losses.c2 == b.losses.c2);
  CHECK(a.losses.c3 == b.losses.c3);
  CHECK(a.losses.lidar_gamma == b.losses.lidar_gamma);
  CHECK(a.losses.sequence_gamma == b.losses.sequence_gamma);
  CHECK(a.losses.max_disparity == b.losses.max_disparity);
  CHECK(a.losses.cs_training == b.losses.cs_training);
  CHECK(a.losses.lidar == b.losses.lidar);
  CHECK(a.optimizer.name == b.optimizer.name);
  CHECK(a.optimizer.lr == b.optimizer.lr);
  CHECK(a.optimizer.weight_decay == b.optimizer.weight_decay);
  CHECK(a.optimizer.betas == b.optimizer.betas);
  CHECK(a.optimizer.eps == b.optimizer.eps);
  CHECK(a.optimizer.momentum == b.optimizer.momentum);
  CHECK(a.optimizer.grad_clip == b.optimizer.grad_clip);
  CHECK(a.optimizer.grad_accum_steps == b.optimizer.grad_accum_steps);
  CHECK(a.schedule.name == b.schedule.name);
  CHECK(a.schedule.steps == b.schedule.steps);
  CHECK(a.schedule.warmup == b.schedule.warmup);
  CHECK(a.schedule.decay_from == b.schedule.decay_from);
  CHECK(a.schedule.final_lr_ratio == b.schedule.final_lr_ratio);
  CHECK(a.intervals.log == b.intervals.log);
  CHECK(a.intervals.checkpoint == b.intervals.checkpoint);
  CHECK(a.intervals.validate == b.intervals.validate);
  CHECK(a.seed == b.seed);
}

}  // namespace rctest
