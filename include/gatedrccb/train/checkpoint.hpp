#pragma once
// Training checkpoints (docs/TRAINING.md, "Checkpoints"). A checkpoint NAME in the run directory DIR is four files:
//   NAME.safetensors        the model's weights (train/gated_rccb_files.hpp's convention for Gated-RCCB; the
//                           state_dict for CREStereo)
//   NAME.json               the run configuration beside them (train::RunConfig), so the weights load alone
//   NAME.optim.safetensors  the optimizer's state (optim/state_file.hpp)
//   NAME.state.json         the rest, written last: {"format": "gatedrccb-train-state", "version": 1, "step",
//                           "scheduler_epoch", "data_position", "generator" and "default_generator" {seed, stream,
//                           offset}, "best" {metric, value, step}, "files": {suffix: {bytes, fnv1a64}}}
// Every file is written atomically (temporary + rename), the state file last: a checkpoint whose state file exists
// is complete. The state file records the size and FNV-1a-64 hash of the other three, and load_checkpoint_state
// checks them before anything is loaded, so a corrupt or truncated checkpoint is refused with an error naming the
// file and what differs ("gatedrccb::Error train: checkpoint DIR/NAME.safetensors is corrupt or truncated: ...").
// copy_checkpoint(dir, from, to) copies one (each file atomically, the state file last): the trainer writes
// ckpt-<step> and copies it to `last` (and to `best`); remove_checkpoint deletes one (state file first).
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/error.hpp"
#include "../core/generator.hpp"
#include "../io/atomic_file.hpp"
#include "../io/calibration.hpp"
#include "../optim/state_file.hpp"

namespace gatedrccb::train {

struct CheckpointState {
  int64_t step = 0;             // optimizer steps done
  int64_t scheduler_epoch = 0;  // the scheduler's last_epoch
  int64_t data_position = 0;    // samples drawn so far (train_data.hpp's position)
  GeneratorState generator, default_generator;
  std::string best_metric;  // "" while no validation ran
  double best_value = std::numeric_limits<double>::quiet_NaN();
  int64_t best_step = -1;
};

inline const std::vector<std::string>& checkpoint_suffixes() {
  static const std::vector<std::string> s = {".safetensors", ".json", ".optim.safetensors"};
  return s;
}
inline std::string checkpoint_state_path(const std::string& dir, const std::string& name) {
  return dir + "/" + name + ".state.json";
}
inline std::string checkpoint_name(int64_t step) {
  char b[32];
  std::snprintf(b, sizeof(b), "ckpt-%06lld", static_cast<long long>(step));
  return b;
}

namespace detail {

inline uint64_t fnv1a64(const std::vector<unsigned char>& b) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : b) h = (h ^ c) * 1099511628211ull;
  return h;
}
inline std::string hex64(uint64_t v) {
  char b[20];
  std::snprintf(b, sizeof(b), "%016llx", static_cast<unsigned long long>(v));
  return b;
}
inline nlohmann::json gen_json(const GeneratorState& g) {
  return {{"seed", g.seed}, {"stream", g.stream}, {"offset", g.offset}};
}
inline GeneratorState gen_from(const nlohmann::json& j, const std::string& path, const char* key) {
  auto u = [&](const char* k) {
    if (!j.contains(k) || !j[k].is_number_unsigned()) fail("train", "checkpoint ", path, ": ", key, ".", k, " is missing");
    return j[k].get<uint64_t>();
  };
  return GeneratorState{u("seed"), u("stream"), u("offset")};
}

}  // namespace detail

// Writes checkpoint `name`: write_weights(weights_path) must write NAME.safetensors and NAME.json (atomically);
// then the optimizer state, then the state file.
template <class T>
void save_checkpoint(const std::string& dir, const std::string& name,
                     const std::function<void(const std::string&)>& write_weights, const optim::Optimizer<T>& opt,
                     const CheckpointState& st) {
  const std::string base = dir + "/" + name;
  write_weights(base + ".safetensors");
  io::save_optimizer_state(opt, base + ".optim.safetensors");
  nlohmann::json j;
  j["format"] = "gatedrccb-train-state";
  j["version"] = 1;
  j["step"] = st.step;
  j["scheduler_epoch"] = st.scheduler_epoch;
  j["data_position"] = st.data_position;
  j["generator"] = detail::gen_json(st.generator);
  j["default_generator"] = detail::gen_json(st.default_generator);
  j["best"] = {{"metric", st.best_metric},
               {"value", std::isfinite(st.best_value) ? nlohmann::json(st.best_value) : nlohmann::json()},
               {"step", st.best_step}};
  nlohmann::json files = nlohmann::json::object();
  for (const auto& s : checkpoint_suffixes()) {
    const auto bytes = io::read_file_bytes(base + s, "save_checkpoint");
    files[s] = {{"bytes", bytes.size()}, {"fnv1a64", detail::hex64(detail::fnv1a64(bytes))}};
  }
  j["files"] = files;
  io::save_json(checkpoint_state_path(dir, name), j, "save_checkpoint");
}

// Reads NAME.state.json and checks the three other files against it; throws a gatedrccb::Error naming the file.
inline CheckpointState load_checkpoint_state(const std::string& dir, const std::string& name) {
  const std::string sp = checkpoint_state_path(dir, name);
  check(io::file_exists(sp), "train", "checkpoint ", dir, "/", name, ": no state file ", sp,
        " (no complete checkpoint of that name)");
  nlohmann::json j;
  try {
    j = io::load_json(sp, "train");
  } catch (const Error& e) {
    fail("train", "checkpoint ", sp, " is corrupt or truncated: ", e.what());
  }
  if (!j.is_object() || j.value("format", std::string()) != "gatedrccb-train-state" || !j.contains("files") ||
      !j["files"].is_object())
    fail("train", "checkpoint ", sp, " is corrupt or truncated: not a gatedrccb-train-state file");
  for (const auto& s : checkpoint_suffixes()) {
    const std::string f = dir + "/" + name + s;
    if (!j["files"].contains(s)) fail("train", "checkpoint ", sp, " does not list its file ", f);
    if (!io::file_exists(f)) fail("train", "checkpoint ", f, " is missing");
    const auto bytes = io::read_file_bytes(f, "train");
    const auto& e = j["files"][s];
    const uint64_t want = e.value("bytes", uint64_t(0));
    const std::string hash = detail::hex64(detail::fnv1a64(bytes));
    if (bytes.size() != want)
      fail("train", "checkpoint ", f, " is corrupt or truncated: ", bytes.size(), " bytes, the checkpoint recorded ",
           want);
    if (hash != e.value("fnv1a64", std::string()))
      fail("train", "checkpoint ", f, " is corrupt or truncated: its FNV-1a-64 hash ", hash, " differs from the ",
           "recorded ", e.value("fnv1a64", std::string()));
  }
  auto i64 = [&](const char* k) {
    if (!j.contains(k) || !j[k].is_number_integer()) fail("train", "checkpoint ", sp, ": \"", k, "\" is missing");
    return j[k].get<int64_t>();
  };
  CheckpointState st;
  st.step = i64("step");
  st.scheduler_epoch = i64("scheduler_epoch");
  st.data_position = i64("data_position");
  st.generator = detail::gen_from(j.value("generator", nlohmann::json::object()), sp, "generator");
  st.default_generator = detail::gen_from(j.value("default_generator", nlohmann::json::object()), sp, "default_generator");
  if (j.contains("best") && j["best"].is_object()) {
    const auto& b = j["best"];
    st.best_metric = b.value("metric", std::string());
    if (b.contains("value") && b["value"].is_number()) st.best_value = b["value"].get<double>();
    st.best_step = b.value("step", int64_t(-1));
  }
  return st;
}

inline void copy_checkpoint(const std::string& dir, const std::string& from, const std::string& to) {
  for (const auto& s : checkpoint_suffixes()) {
    const auto b = io::read_file_bytes(dir + "/" + from + s, "copy_checkpoint");
    io::write_file_atomic(dir + "/" + to + s, b.data(), b.size(), "copy_checkpoint");
  }
  const auto b = io::read_file_bytes(checkpoint_state_path(dir, from), "copy_checkpoint");
  io::write_file_atomic(checkpoint_state_path(dir, to), b.data(), b.size(), "copy_checkpoint");
}

inline void remove_checkpoint(const std::string& dir, const std::string& name) {
  std::remove(checkpoint_state_path(dir, name).c_str());
  for (const auto& s : checkpoint_suffixes()) std::remove((dir + "/" + name + s).c_str());
}

}  // namespace gatedrccb::train
