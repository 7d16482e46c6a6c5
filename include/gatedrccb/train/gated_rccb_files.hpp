#pragma once
// A Gated-RCCB model on disk: the weights and, beside them, the configuration they belong to (docs/NETWORK.md,
// "Inference"). The convention: weights "<dir>/<name>.safetensors" (models/gated_rccb_weights.hpp) and the run
// configuration JSON "<dir>/<name>.json" (train::RunConfig, train/run_config.hpp; its model section says how to build
// the network). A trainer writes both; inference reads the JSON beside the weights unless a config path is given.
//
//   gated_rccb_config_path(weights) -> "<dir>/<name>.json" (the weights path must end in .safetensors)
//   run_config_for(model_config) -> train::RunConfig: the cpu preset's sections with this model, the loss switches
//     the modality cannot use turned off (cs_training without both camera types, c1 without a second view, c2
//     without the albedo head), so that the file validates
//   save_gated_rccb(model, weights_path, run = nullptr): the weights, then the JSON beside them (run, with its model
//     section replaced by the model's config, or run_config_for(model.config)); each file written atomically
//   load_gated_rccb<T>(weights_path, config_path = "") -> LoadedGatedRCCB<T> {model (eval mode), run, config_path}:
//     reads the JSON (beside the weights unless config_path is given), builds the model of its model section, loads
//     the weights by name (load_gated_rccb_weights: a file of another model or configuration is refused, saying
//     so). Errors are gatedrccb::Error naming the file: a missing weights or config file, a config of another model
//     (model.name crestereo), a corrupt file.
//
// The run configuration is read and written only through train::load_run_config / train::save_run_config /
// train::RunConfig; if that format moves (e.g. to train/), the include below is the one line to change.
#include <memory>
#include <string>

#include "../core/error.hpp"
#include "../core/generator.hpp"
#include "../io/atomic_file.hpp"
#include "../train/run_config.hpp"
#include "../models/gated_rccb.hpp"
#include "../models/gated_rccb_weights.hpp"
#include "run_config.hpp"

namespace gatedrccb {
namespace train {

inline std::string gated_rccb_config_path(const std::string& weights_path) {
  const std::string ext = ".safetensors";
  const bool ok = weights_path.size() > ext.size() &&
                  weights_path.compare(weights_path.size() - ext.size(), ext.size(), ext) == 0 &&
                  weights_path[weights_path.size() - ext.size() - 1] != '/';
  check(ok, "gated_rccb_config_path", weights_path, ": weights files are named <name>.safetensors (their config is ",
        "<name>.json beside them)");
  return weights_path.substr(0, weights_path.size() - ext.size()) + ".json";
}

inline train::RunConfig run_config_for(const models::GatedRCCBConfig& m) {
  train::RunConfig rc;
  rc.model.name = train::ModelKind::GatedRCCB;
  rc.model.gated_rccb = m;
  if (!m.cross_spectral()) rc.losses.cs_training = false;
  if (!m.target_pair() && !m.cross_spectral()) rc.losses.c1 = 0;
  if (!m.albedo_head) rc.losses.c2 = 0;
  return rc;
}

template <class T>
void save_gated_rccb(const models::GatedRCCBStereo<T>& model, const std::string& weights_path,
                     const train::RunConfig* run = nullptr) {
  const std::string json = gated_rccb_config_path(weights_path);
  train::RunConfig rc = run ? *run : run_config_for(model.config);
  rc.model.name = train::ModelKind::GatedRCCB;
  rc.model.gated_rccb = model.config;
  rc.validate(json);  // before either file is written
  models::save_gated_rccb_weights(model, weights_path);
  train::save_run_config(json, rc);
}

template <class T>
struct LoadedGatedRCCB {
  std::shared_ptr<models::GatedRCCBStereo<T>> model;  // in eval mode
  train::RunConfig run;                                  // the configuration file's content
  std::string config_path;                            // the file it came from
};

template <class T>
LoadedGatedRCCB<T> load_gated_rccb(const std::string& weights_path, const std::string& config_path = "",
                                   Generator& gen = default_generator()) {
  const char* op = "load_gated_rccb";
  check(io::file_exists(weights_path), op, weights_path, ": no such weights file");
  LoadedGatedRCCB<T> r;
  r.config_path = config_path.empty() ? gated_rccb_config_path(weights_path) : config_path;
  if (!io::file_exists(r.config_path))
    fail(op, r.config_path, ": no such config file", config_path.empty()
                                                         ? " (the config of " + weights_path +
                                                               " is expected beside it as <name>.json; or give its path)"
                                                         : std::string());
  r.run = train::load_run_config(r.config_path);
  if (r.run.model.name != train::ModelKind::GatedRCCB)
    fail(op, r.config_path, ": model.name is ", to_string(r.run.model.name), ", not gated-rccb: not the config ",
         "of a Gated-RCCB network");
  r.model = std::make_shared<models::GatedRCCBStereo<T>>(r.run.model.gated_rccb, gen);
  r.model->eval();
  models::load_gated_rccb_weights(*r.model, weights_path);
  return r;
}

}  // namespace train
}  // namespace gatedrccb
