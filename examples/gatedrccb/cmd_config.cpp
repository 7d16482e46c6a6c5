// `gatedrccb config`: the run configuration (train/run_config.hpp, docs/CONFIG.md).
//   gatedrccb config --preset NAME              the preset's complete JSON on standard output, nothing else
//   gatedrccb config --preset NAME --out FILE   the same, written to FILE (temporary name + rename)
//   gatedrccb config --check FILE               "ok", or the error on standard error and exit status 1
//   gatedrccb config --help                     the options and every preset with its description
#include <cstdio>
#include <memory>
#include <string>

#include <gatedrccb/core/error.hpp>

#include "commands.hpp"
#include "config_cmd.hpp"

namespace {

namespace gr = gatedrccb;
namespace cfg = gatedrccb_cli::config;

struct ConfigOptions {
  std::string preset, check, out;
};

int run_config(const ConfigOptions& o) {
  if (o.preset.empty() == o.check.empty()) gr::fail("config", "give either --preset NAME or --check FILE");
  if (!o.check.empty()) {
    if (!o.out.empty()) gr::fail("config", "--out goes with --preset");
    cfg::check_file(o.check);
    std::printf("ok\n");
    return 0;
  }
  if (!o.out.empty()) {
    gr::train::save_run_config(o.out, gr::train::run_config_preset(o.preset));
    return 0;
  }
  const std::string text = cfg::preset_json(o.preset);
  std::fwrite(text.data(), 1, text.size(), stdout);
  return std::fflush(stdout) == 0 ? 0 : 1;
}

gatedrccb_cli::Registrar reg({"config", "Print a preset run configuration as JSON, or check a configuration file",
                              [](CLI::App& sub) -> std::function<int()> {
                                auto o = std::make_shared<ConfigOptions>();
                                sub.add_option("--preset", o->preset, "preset to print (listed below)");
                                sub.add_option("--check", o->check, "configuration file to load and validate");
                                sub.add_option("--out", o->out, "with --preset: write the JSON to this file");
                                sub.footer(cfg::presets_help());
                                return [o]() { return run_config(*o); };
                              }});

}  // namespace
