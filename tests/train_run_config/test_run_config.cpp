// train/run_config.hpp and train/run_config_presets.hpp: the run configuration as JSON. Round trips (every preset, and a
// configuration with every field away from its default), the strict reader's errors (unknown keys with their JSON
// path and a did-you-mean, wrong types, invalid values, the model's own validate()), files (missing, truncated,
// atomic saving), the presets' content and the crop rule.
#include <doctest/doctest.h>

#include <csignal>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <sys/resource.h>
#include <vector>

#include <gatedrccb/train/run_config.hpp>
#include <gatedrccb/train/run_config_presets.hpp>

#include "../io_files/io_test_util.hpp"
#include "gradcheck.hpp"
#include "run_config_test_util.hpp"

namespace io = gatedrccb::io;
namespace train = gatedrccb::train;
namespace models = gatedrccb::models;
using nlohmann::json;
using rctest::check_same;

namespace {

train::RunConfig from(const json& j) { return train::run_config_from_json(j, "cfg.json"); }

// The cpu preset's JSON with one value replaced (a JSON pointer such as "/data/batch").
json with(const std::string& pointer, const json& value) {
  json j = train::to_json(train::RunConfig{});
  j[json::json_pointer(pointer)] = value;
  return j;
}

// Every leaf of a JSON object as path -> value (arrays are leaves).
void flatten(const json& j, const std::string& path, std::map<std::string, json>& out) {
  if (j.is_object())
    for (auto it = j.begin(); it != j.end(); ++it) flatten(it.value(), path.empty() ? it.key() : path + "." + it.key(), out);
  else
    out[path] = j;
}
std::set<std::string> differing_keys(const json& a, const json& b) {
  std::map<std::string, json> fa, fb;
  flatten(a, "", fa);
  flatten(b, "", fb);
  std::set<std::string> d;
  for (const auto& [k, v] : fa)
    if (!fb.count(k) || fb[k] != v) d.insert(k);
  for (const auto& [k, v] : fb)
    if (!fa.count(k)) d.insert(k);
  return d;
}

std::vector<std::string> files_in(const std::string& dir) {
  std::vector<std::string> r;
  for (const auto& e : std::filesystem::directory_iterator(dir)) r.push_back(e.path().filename().string());
  return r;
}

// A Gated-RCCB configuration with every field away from its default (and still valid).
train::RunConfig every_field_changed() {
  train::RunConfig c;
  auto& g = c.model.gated_rccb;
  g.modality = models::Modality::RccbGated;
  g.full_resolution = false;
  g.pose_refinement = false;
  g.attention_fusion = false;
  g.backbone = models::BackboneKind::CREStereo;
  g.target = models::Camera::RccbLeft;  // rccb-gated allows the left cameras
  g.resolution_ratio = 2;
  g.gated_channels = 4;
  g.rccb_channels = 1;
  g.mpvit = "tiny";
  g.feature_channels = 96;
  g.encoder_stem = 24;
  g.encoder_layers = {16, 24, 40};
  g.drop_path_rate = 0.125;
  g.iterations = {1, 3, 7};
  g.groups = 3;
  g.search_schedule = {{5, 5, 2}, {1, 25, 1}, {25, 1, 3}};
  g.offset_range = 1.5;
  g.attention_heads = 6;
  g.modality_period = 3;
  g.csm_period = 5;
  g.csm_norm = gatedrccb::nn::AttentionNorm::Batch;
  g.fusion_reduction = 8;
  g.posenet_hidden = 48;
  g.posenet_downsamples = 4;
  g.min_disparity = 0.0625;
  g.albedo_head = false;
  c.model.recompute_update = true;
  c.data.split = "train_night";
  c.data.val_split = "val_night";
  c.data.crop = {96, 160};
  c.data.batch = 3;
  c.data.num_workers = 0;
  c.data.prefetch = 5;
  c.data.augment = {false, false, false, false, false};  // the other four are crestereo's (below)
  c.losses = {0.3, 0, 2.5, 0.85, 0.7, 192, false, train::LidarKind::Sparse,
              {gatedrccb::models::Camera::RccbLeft, gatedrccb::models::Camera::GatedLeft}};
  c.optimizer.name = train::OptimizerKind::SGD;
  c.optimizer.lr = 1.0 / 3.0;  // not a short decimal: the text must round-trip the double exactly
  c.optimizer.weight_decay = 2e-5;
  c.optimizer.betas = {0.8, 0.95};
  c.optimizer.eps = 1e-6;
  c.optimizer.momentum = 0.5;
  c.optimizer.grad_clip = 0;
  c.optimizer.grad_accum_steps = 4;
  c.schedule = {train::ScheduleKind::Piecewise, 777, 7, 500, 0.1};
  c.intervals = {0, 33, 0};
  c.seed = 18446744073709551615ull;
  return c;
}

}  // namespace

TEST_CASE("run_config: every preset validates and round-trips through JSON and its text") {
  const auto names = train::run_config_presets();
  REQUIRE(names.size() == 12);
  for (const auto& n : names) {
    CAPTURE(n);
    const train::RunConfig c = train::run_config_preset(n);
    CHECK_NOTHROW(c.validate());
    if (c.model.name == train::ModelKind::GatedRCCB)
      CHECK_NOTHROW(c.model.gated_rccb.validate());
    else
      CHECK_NOTHROW(c.model.crestereo.validate());
    const json j = train::to_json(c);
    const train::RunConfig back = from(j);
    check_same(c, back);
    CHECK(train::to_json(back) == j);
    const train::RunConfig text = from(json::parse(j.dump(2)));
    check_same(c, text);
    CHECK(!train::run_config_preset_description(n).empty());
  }
}

TEST_CASE("run_config: a configuration with every field changed round-trips (each key is read back)") {
  const train::RunConfig c = every_field_changed();
  REQUIRE_NOTHROW(c.validate());
  const json j = train::to_json(c);
  check_same(c, from(json::parse(j.dump())));
  CHECK(train::to_json(from(j)) == j);

  train::RunConfig s;  // and CREStereo's section
  s.model.name = train::ModelKind::CREStereo;
  s.model.crestereo = {16, {8, 16, 24}, 48, 2, {{3, 3, 2}}, 0.75, 3, 3};
  s.model.iters = 7;
  s.data.augment = {true, false, true, true, true};
  s.losses.c1 = s.losses.c2 = 0;
  s.losses.cs_training = false;
  REQUIRE_NOTHROW(s.validate());
  const json js = train::to_json(s);
  CHECK(js["model"].size() == 4);  // name, crestereo, iters, recompute_update: no gated_rccb section
  check_same(s, from(json::parse(js.dump())));
}

TEST_CASE("run_config: missing keys take the defaults (RunConfig{} is the cpu preset)") {
  check_same(from(json::object()), train::RunConfig{});
  check_same(train::run_config_preset("cpu"), train::RunConfig{});
  const train::RunConfig c = from(json::parse(R"({"data": {"batch": 2}, "model": {"gated_rccb": {"groups": 8}}})"));
  CHECK(c.data.batch == 2);
  CHECK(c.model.gated_rccb.groups == 8);
  CHECK(c.model.gated_rccb.feature_channels == 64);
  CHECK(c.data.crop == std::array<int64_t, 2>{64, 128});
  CHECK(c.optimizer.lr == 4e-4);
  // A crestereo model without its section: CREStereoConfig::cpu_small() and I = 10.
  const train::RunConfig s = from(json::parse(
      R"({"model": {"name": "crestereo"}, "losses": {"c1": 0, "c2": 0, "cs_training": false}})"));
  rctest::check_same_crestereo(s.model.crestereo, models::CREStereoConfig::cpu_small());
  CHECK(s.model.iters == 10);
}

TEST_CASE("run_config: unknown keys are errors naming their JSON path, with a did-you-mean") {
  CHECK_GR_ERROR(from(with("/model/gated_rccb/modalty", "mono-gated")),
                 "run_config: cfg.json: model.gated_rccb.modalty: unknown key (did you mean modality?)");
  CHECK_GR_ERROR(from(with("/sead", 3)), "run_config: cfg.json: sead: unknown key (did you mean seed?)");
  CHECK_GR_ERROR(from(with("/data/augment/flp", true)), "cfg.json: data.augment.flp: unknown key (did you mean flip?)");
  CHECK_GR_ERROR(from(with("/optimizer/learning_rate", 0.1)), "optimizer.learning_rate: unknown key (expected one of ",
                 "name, lr, weight_decay");
  CHECK_GR_ERROR(from(with("/xyzzy", 1)), "cfg.json: xyzzy: unknown key (expected one of version, model, data");
  CHECK_GR_ERROR(from(with("/model/kind", "crestereo")), "model.kind: unknown key");
  json j = train::to_json(train::run_config_preset("crestereo"));
  j["model"]["crestereo"]["stem_channel"] = 3;
  CHECK_GR_ERROR(from(j), "model.crestereo.stem_channel: unknown key (did you mean stem_channels?)");
  // The other model's section, and crestereo's iters under gated-rccb.
  CHECK_GR_ERROR(from(with("/model/crestereo", json::object())),
                 "model.crestereo: this section is for model crestereo, but model.name is gated-rccb");
  CHECK_GR_ERROR(from(with("/model/iters", 10)), "model.iters: model crestereo only");
  j = train::to_json(train::run_config_preset("crestereo"));
  j["model"]["gated_rccb"] = json::object();
  CHECK_GR_ERROR(from(j), "model.gated_rccb: this section is for model gated-rccb");
}

TEST_CASE("run_config: wrong types are errors naming the path and the value found") {
  CHECK_GR_ERROR(from(with("/data/batch", "4")), "cfg.json: data.batch: expected an integer, got string \"4\"");
  CHECK_GR_ERROR(from(with("/data/batch", 4.5)), "data.batch: expected an integer, got number 4.5");
  CHECK_GR_ERROR(from(with("/data/batch", nullptr)), "data.batch: expected an integer, got null");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/full_resolution", 1)),
                 "model.gated_rccb.full_resolution: expected true or false, got number 1");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/iterations", json::parse(R"([2, "x", 4])"))),
                 "model.gated_rccb.iterations[1]: expected an integer");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/search_schedule", json::parse("[[1, 9, 1], [3, 3]]"))),
                 "model.gated_rccb.search_schedule[1]: expected a window [rows, cols, dilation]");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/search_schedule", json::parse("[[1, 9, 1.5]]"))),
                 "model.gated_rccb.search_schedule[0][2]: expected an integer");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/mpvit", 3)), "model.gated_rccb.mpvit: expected a string");
  CHECK_GR_ERROR(from(with("/optimizer/betas", json::parse("[0.9]"))), "optimizer.betas: expected an array of 2 numbers");
  CHECK_GR_ERROR(from(with("/optimizer/lr", "1e-3")), "optimizer.lr: expected a number, got string");
  CHECK_GR_ERROR(from(with("/data/crop", json::parse("[64, 128, 3]"))), "data.crop: expected an array of 2 integers");
  CHECK_GR_ERROR(from(with("/seed", -1)), "seed: expected a non-negative integer, got number -1");
  CHECK_GR_ERROR(from(with("/intervals/log", 9223372036854775808ull)), "intervals.log: integer out of range");
  CHECK_GR_ERROR(from(with("/data", json::array())), "cfg.json: data: expected an object, got array");
  CHECK_GR_ERROR(from(with("/model", "gated-rccb")), "cfg.json: model: expected an object, got string");
  CHECK_GR_ERROR(from(json::array()), "run_config: cfg.json: (top level): a run configuration is a JSON object");
  CHECK(from(with("/losses/c1", 2)).losses.c1 == 2.0);  // an integer is a number
}

TEST_CASE("run_config: invalid values are errors naming the path; the model's validate() message is kept") {
  CHECK_GR_ERROR(from(with("/model/gated_rccb/modality", "stereo")),
                 "cfg.json: model.gated_rccb.modality: unknown modality 'stereo' (expected stereo-rccb-gated");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/csm_norm", "layer")), "model.gated_rccb.csm_norm: unknown norm 'layer'");
  CHECK_GR_ERROR(from(with("/model/name", "raft")), "model.name: unknown model 'raft' (expected gated-rccb or crestereo)");
  CHECK_GR_ERROR(from(with("/losses/lidar", "dense")), "losses.lidar: unknown lidar kind 'dense'");
  CHECK_GR_ERROR(from(with("/optimizer/name", "lamb")), "optimizer.name: unknown optimizer 'lamb'");
  CHECK_GR_ERROR(from(with("/schedule/name", "cosine")), "schedule.name: unknown schedule 'cosine'");
  CHECK_GR_ERROR(from(with("/version", 2)), "version: this build reads version 1, got 2");
  // The model's own checks, message kept.
  json j = with("/model/gated_rccb/modality", "mono-gated");
  CHECK_GR_ERROR(from(j), "run_config: cfg.json: model.gated_rccb: GatedRCCBConfig: full_resolution needs the RCCB");
  CHECK_GR_ERROR(from(with("/model/gated_rccb/groups", 5)), "model.gated_rccb: GatedRCCBConfig: groups=5 must divide");
  j = train::to_json(train::run_config_preset("crestereo"));
  j["model"]["crestereo"]["coarse_divisor"] = 0;
  CHECK_GR_ERROR(from(j), "model.crestereo: CREStereoConfig: coarse_divisor must be positive");
  j["model"]["crestereo"]["coarse_divisor"] = 2;
  j["model"]["iters"] = 0;
  CHECK_GR_ERROR(from(j), "model.iters: must be >= 1");
  // The run's own checks.
  CHECK_GR_ERROR(from(with("/data/crop", json::parse("[48, 128]"))), "data.crop: [48, 128] must be positive multiples of 32");
  CHECK_GR_ERROR(from(with("/data/batch", 0)), "data.batch: must be >= 1, got 0");
  CHECK_GR_ERROR(from(with("/data/split", "")), "data.split: must not be empty");
  CHECK_GR_ERROR(from(with("/losses/lidar_gamma", 1.5)), "losses.lidar_gamma: must be in (0, 1]");
  CHECK_GR_ERROR(from(with("/losses/c2", -1)), "losses.c2: must be >= 0");
  j = with("/losses", json::parse(R"({"c1": 0, "c2": 0, "c3": 0})"));
  CHECK_GR_ERROR(from(j), "losses: c1, c2 and c3 are all 0");
  j = train::to_json(train::run_config_preset("stereo-gated"));
  j["losses"]["cs_training"] = true;
  CHECK_GR_ERROR(from(j), "losses.cs_training: the cross-spectral training", "modality stereo-gated");
  j = train::to_json(train::run_config_preset("mono-gated"));
  j["losses"]["c1"] = 1;
  CHECK_GR_ERROR(from(j), "losses.c1: the reprojection loss needs a second view", "mono-gated");
  j = train::to_json(train::run_config_preset("stereo-rccb"));
  j["losses"]["c2"] = 1;
  CHECK_GR_ERROR(from(j), "losses.c2: the gated reconstruction loss reads the albedo head");
  j = train::to_json(train::run_config_preset("crestereo"));
  j["losses"]["c1"] = 1;
  CHECK_GR_ERROR(from(j), "losses: model crestereo trains on its L1 sequence loss alone");
  CHECK_GR_ERROR(from(with("/optimizer/lr", 0)), "optimizer.lr: must be positive");
  CHECK_GR_ERROR(from(with("/optimizer/betas", json::parse("[0.9, 1.0]"))), "optimizer.betas: [0.9, 1] must lie in [0, 1)");
  CHECK_GR_ERROR(from(with("/optimizer/grad_accum_steps", 0)), "optimizer.grad_accum_steps: must be >= 1");
  CHECK_GR_ERROR(from(with("/schedule/warmup", 0)), "schedule.warmup: onecycle needs 1 <= warmup < steps = 2000");
  j = train::to_json(train::run_config_preset("crestereo"));
  j["schedule"]["decay_from"] = 10;
  CHECK_GR_ERROR(from(j), "schedule.decay_from: must be in [warmup = 40, steps = 2000], got 10");
  CHECK_GR_ERROR(from(with("/intervals/validate", -1)), "intervals.validate: must be >= 0");
}

TEST_CASE("run_config: a missing, truncated, empty or non-JSON file is a gatedrccb::Error naming the file") {
  const std::string missing = iotest::tmp_path("no_such_config.json");
  CHECK_GR_ERROR(train::load_run_config(missing), "load_run_config", missing, "cannot open");
  const std::string good = iotest::tmp_path("good.json");
  train::save_run_config(good, train::run_config_preset("paper"));
  const std::string text = iotest::read_bytes(good);
  REQUIRE(text.size() > 100);
  check_same(train::load_run_config(good), train::run_config_preset("paper"));
  const std::string trunc = iotest::tmp_path("truncated.json");
  for (size_t n : {size_t(0), size_t(1), text.size() / 2, text.size() - 3}) {
    CAPTURE(n);
    iotest::write_bytes(trunc, text.substr(0, n));
    CHECK_GR_ERROR(train::load_run_config(trunc), "load_run_config", trunc, "not valid JSON");
  }
  iotest::write_bytes(trunc, std::string("\x00\xff\x93NUMPY", 8));
  CHECK_GR_ERROR(train::load_run_config(trunc), "load_run_config", trunc, "not valid JSON");
  iotest::write_bytes(trunc, std::string(100, '[') + std::string(100, ']'));
  CHECK_GR_ERROR(train::load_run_config(trunc), "load_run_config", trunc, "nested deeper");
  // Valid JSON, bad content: the message names the file and the key.
  iotest::write_bytes(trunc, R"({"data": {"bacth": 2}})");
  CHECK_GR_ERROR(train::load_run_config(trunc), "run_config: " + trunc + ": data.bacth: unknown key (did you mean batch?)");
  const std::string dir = iotest::tmp_path("a_folder.json");
  std::filesystem::create_directories(dir);
  CHECK_GR_ERROR(train::load_run_config(dir), "load_run_config", dir);
}

TEST_CASE("save_run_config: temporary file + rename; a failed or refused write leaves the old file") {
  const std::string d = iotest::tmp_path("atomic");
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  const std::string path = d + "/run.json";
  train::save_run_config(path, train::run_config_preset("cpu"));
  train::save_run_config(path, train::run_config_preset("paper"));  // replaces
  CHECK(files_in(d) == std::vector<std::string>{"run.json"});
  const std::string before = iotest::read_bytes(path);
  CHECK(before == train::to_json(train::run_config_preset("paper")).dump(2) + "\n");

  // An invalid configuration is refused before anything is written.
  train::RunConfig bad = train::run_config_preset("cpu");
  bad.data.batch = 0;
  CHECK_GR_ERROR(train::save_run_config(path, bad), "run_config: " + path + ": data.batch");
  CHECK(iotest::read_bytes(path) == before);
  CHECK(files_in(d) == std::vector<std::string>{"run.json"});

  // A write that fails half-way (the file size limit, which binds root too): the temporary file is removed and
  // the old file is untouched.
  struct rlimit old {};
  REQUIRE(::getrlimit(RLIMIT_FSIZE, &old) == 0);
  auto* prev = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit small = old;
  small.rlim_cur = 64;
  REQUIRE(::setrlimit(RLIMIT_FSIZE, &small) == 0);
  bool threw = false;
  std::string msg;
  try {
    train::save_run_config(path, train::run_config_preset("cpu"));
  } catch (const gatedrccb::Error& e) {
    threw = true;
    msg = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, prev);
  CHECK(threw);
  CHECK(msg.find("save_run_config") != std::string::npos);
  CHECK(msg.find(path) != std::string::npos);
  CHECK(iotest::read_bytes(path) == before);
  CHECK(files_in(d) == std::vector<std::string>{"run.json"});

  // A rename that fails (a folder in the way): no temporary file is left either.
  const std::string folder = d + "/folder.json";
  std::filesystem::create_directories(folder + "/x");
  CHECK_GR_ERROR(train::save_run_config(folder, train::run_config_preset("cpu")), "save_run_config", folder, "rename");
  CHECK(files_in(d).size() == 2);
}

TEST_CASE("presets: the JSON is stable (spot checks) and each Table 3 row changes only its switches") {
  const json cpu = train::to_json(train::run_config_preset("cpu"));
  CHECK(cpu["version"] == 1);
  CHECK(cpu["model"]["name"] == "gated-rccb");
  CHECK(cpu["model"]["gated_rccb"]["modality"] == "stereo-rccb-gated");
  CHECK(cpu["model"]["gated_rccb"]["mpvit"] == "cpu");
  CHECK(cpu["model"]["gated_rccb"]["feature_channels"] == 64);
  CHECK(cpu["model"]["gated_rccb"]["iterations"] == json::parse("[2, 2, 4]"));
  CHECK(cpu["model"]["gated_rccb"]["search_schedule"] == json::parse("[[1, 9, 1], [3, 3, 1]]"));
  CHECK(cpu["model"]["gated_rccb"]["csm_norm"] == "group");
  CHECK(cpu["model"]["gated_rccb"]["target"] == "gated-left");
  CHECK(cpu["data"]["split"] == "train");
  CHECK(cpu["data"]["crop"] == json::parse("[64, 128]"));
  CHECK(cpu["losses"]["lidar_gamma"] == 0.9);
  CHECK(cpu["losses"]["sequence_gamma"] == 0.8);
  CHECK(cpu["losses"]["lidar"] == "accumulated");
  CHECK(cpu["optimizer"]["name"] == "adamw");
  CHECK(cpu["schedule"]["name"] == "onecycle");
  CHECK(cpu["seed"] == 1);
  CHECK(cpu["model"].size() == 3);  // name, gated_rccb, recompute_update
  CHECK(cpu["model"]["recompute_update"] == false);

  const json paper = train::to_json(train::run_config_preset("paper"));
  CHECK(paper["model"]["gated_rccb"]["mpvit"] == "small");
  CHECK(paper["model"]["gated_rccb"]["feature_channels"] == 256);
  CHECK(paper["model"]["gated_rccb"]["iterations"] == json::parse("[5, 5, 10]"));
  CHECK(paper["model"]["gated_rccb"]["backbone"] == "mpvit");
  CHECK(paper["losses"]["cs_training"] == true);

  const json cre = train::to_json(train::run_config_preset("crestereo"));
  CHECK(cre["model"]["name"] == "crestereo");
  CHECK(cre["model"]["iters"] == 10);
  CHECK(cre["model"]["crestereo"]["feature_channels"] == 128);
  CHECK(cre["model"]["crestereo"]["layer_channels"] == json::parse("[32, 48, 64]"));
  CHECK(cre["optimizer"]["name"] == "adam");
  CHECK(cre["optimizer"]["lr"] == 4e-4);
  CHECK(cre["optimizer"]["betas"] == json::parse("[0.9, 0.999]"));
  CHECK(cre["schedule"]["name"] == "piecewise");
  CHECK(cre["schedule"]["warmup"] == 40);
  CHECK(cre["schedule"]["decay_from"] == 1200);
  CHECK(cre["schedule"]["final_lr_ratio"] == 0.05);
  CHECK(cre["losses"]["sequence_gamma"] == 0.8);
  CHECK(cre.dump().find("gated_rccb") == std::string::npos);

  const std::string G = "model.gated_rccb.";
  const std::map<std::string, std::set<std::string>> rows = {
      {"no-full-resolution", {G + "full_resolution"}},
      {"no-cs-training", {"losses.cs_training", "losses.c1", "losses.c2", "losses.lidar"}},
      {"no-pose-refinement", {G + "pose_refinement"}},
      {"no-attention-fusion", {G + "attention_fusion"}},
      {"no-mpvit", {G + "backbone"}},
      {"rccb-gated", {G + "modality"}},
      {"mono-gated", {G + "modality", G + "full_resolution", G + "pose_refinement", G + "attention_fusion",
                      "losses.cs_training", "losses.c1"}},
      {"stereo-gated",
       {G + "modality", G + "full_resolution", G + "pose_refinement", G + "attention_fusion", "losses.cs_training"}},
      {"stereo-rccb", {G + "modality", G + "full_resolution", G + "pose_refinement", G + "attention_fusion",
                       "losses.cs_training", G + "target", G + "albedo_head", "losses.c2"}},
  };
  for (const auto& row : rows) {
    const std::string& name = row.first;  // not a structured binding: CAPTURE's lambda cannot capture one in C++17
    CAPTURE(name);
    CHECK(differing_keys(paper, train::to_json(train::run_config_preset(name))) == row.second);
  }
  const json mono = train::to_json(train::run_config_preset("mono-gated"));
  CHECK(mono["model"]["gated_rccb"]["modality"] == "mono-gated");
  CHECK(mono["model"]["gated_rccb"]["full_resolution"] == false);
  CHECK(train::to_json(train::run_config_preset("no-mpvit"))["model"]["gated_rccb"]["backbone"] == "crestereo");
  CHECK(train::to_json(train::run_config_preset("stereo-rccb"))["model"]["gated_rccb"]["target"] == "rccb-left");
  CHECK(train::to_json(train::run_config_preset("no-cs-training"))["losses"]["lidar"] == "sparse");
}

TEST_CASE("presets: an unknown name is an error listing the presets") {
  CHECK_GR_ERROR(train::run_config_preset("papr"), "run_config_preset: unknown preset 'papr' (presets: cpu, paper, crestereo, ",
                 "no-full-resolution", "stereo-rccb)");
  CHECK_GR_ERROR(train::run_config_preset_description(""), "unknown preset ''");
}

TEST_CASE("crop_plan: the crop is clamped to the frame and padded up to a multiple of 32") {
  train::RunConfig c = train::run_config_preset("paper");
  c.data.crop = {128, 256};
  train::CropPlan p = train::crop_plan(c, 720, 1280);
  CHECK(p.crop_h == 128);
  CHECK(p.crop_w == 256);
  CHECK(p.input_h == 128);
  CHECK(p.input_w == 256);
  p = train::crop_plan(c, 100, 250);
  CHECK(p.crop_h == 100);
  CHECK(p.crop_w == 250);
  CHECK(p.input_h == 128);
  CHECK(p.input_w == 256);
  p = train::crop_plan(c, 64, 1000);
  CHECK(p.crop_h == 64);
  CHECK(p.input_h == 64);
  CHECK_GR_ERROR(train::crop_plan(c, 0, 10), "crop_plan", "non-empty");
}

TEST_CASE("run_config: edit distance of the did-you-mean") {
  using train::detail::edit_distance;
  CHECK(edit_distance("modalty", "modality") == 1);
  CHECK(edit_distance("", "abc") == 3);
  CHECK(edit_distance("kitten", "sitting") == 3);
  CHECK(edit_distance("seed", "seed") == 0);
}
