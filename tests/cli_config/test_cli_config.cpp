// `gatedrccb config` (examples/gatedrccb/cmd_config.cpp): its pure parts through config_cmd.hpp, and the built
// program itself: --preset prints the preset's JSON on standard output and nothing else, --help lists every preset,
// an unknown preset or a bad file exits non-zero with the message on standard error, --check prints "ok".
// The program is looked up next to this test's build folder (<build>/examples/gatedrccb, from
// <build>/tests/test_cli_config), or at $GATEDRCCB_CLI. Where the build has no CLI target (examples off, or no
// CLI11) those cases are skipped with a message; where it has one that is not built yet, they fail.
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include <gatedrccb/train/run_config.hpp>
#include <gatedrccb/train/run_config_presets.hpp>

#include "../../examples/gatedrccb/config_cmd.hpp"
#include "../io_files/io_test_util.hpp"
#include "../train_run_config/run_config_test_util.hpp"
#include "cli_run.hpp"
#include "gradcheck.hpp"

namespace fs = std::filesystem;
namespace io = gatedrccb::io;
namespace train = gatedrccb::train;
namespace cfg = gatedrccb_cli::config;
using nlohmann::json;

namespace {

using clitest::Run;
Run run(const std::string& cli, const std::string& args) { return clitest::run_cli(cli, args); }

}  // namespace

TEST_CASE("config: the help text lists every preset with its description") {
  const std::string h = cfg::presets_help();
  for (const auto& n : train::run_config_presets()) {
    CAPTURE(n);
    CHECK(h.find("  " + n + " ") != std::string::npos);
    CHECK(h.find(train::run_config_preset_description(n)) != std::string::npos);
  }
}

TEST_CASE("config: a preset's text is its complete JSON, 2-space indented, and loads back") {
  for (const auto& n : train::run_config_presets()) {
    CAPTURE(n);
    const std::string t = cfg::preset_json(n);
    CHECK(t == train::to_json(train::run_config_preset(n)).dump(2) + "\n");
    rctest::check_same(train::run_config_from_json(json::parse(t), "stdout"), train::run_config_preset(n));
  }
  CHECK(cfg::preset_json("cpu").rfind("{\n  \"data\": {\n    \"augment\": {\n      \"", 0) == 0);
  CHECK_GR_ERROR(cfg::preset_json("gpu"), "unknown preset 'gpu'");
  CHECK_GR_ERROR(cfg::check_file(iotest::tmp_path("none.json")), "load_run_config", "none.json");
}

TEST_CASE("gatedrccb config: the program") {
  GATEDRCCB_CLI_OR_SKIP(cli);

  Run r = run(cli, "config --preset cpu");
  CHECK(r.status == 0);
  CHECK(r.err.empty());
  const json j = json::parse(r.out);  // stdout holds the JSON and nothing else
  rctest::check_same(train::run_config_from_json(j, "stdout"), train::run_config_preset("cpu"));
  CHECK(r.out == cfg::preset_json("cpu"));

  r = run(cli, "config --preset crestereo");
  CHECK(r.status == 0);
  CHECK(json::parse(r.out)["model"]["name"] == "crestereo");

  r = run(cli, "config --help");
  CHECK(r.status == 0);
  for (const auto& n : train::run_config_presets()) {
    CAPTURE(n);
    CHECK(r.out.find("  " + n + " ") != std::string::npos);
    CHECK(r.out.find(train::run_config_preset_description(n)) != std::string::npos);
  }

  r = run(cli, "config --preset no-such-preset");
  CHECK(r.status != 0);
  CHECK(r.out.empty());
  CHECK(r.err.find("unknown preset 'no-such-preset'") != std::string::npos);
  CHECK(r.err.find("paper") != std::string::npos);

  // --check: a written preset is ok; a file with an unknown key is not, and the message names it.
  const std::string good = iotest::tmp_path("cli_good.json");
  r = run(cli, "config --preset mono-gated --out '" + good + "'");
  CHECK(r.status == 0);
  CHECK(r.out.empty());
  r = run(cli, "config --check '" + good + "'");
  CHECK(r.status == 0);
  CHECK(r.out == "ok\n");
  const std::string bad = iotest::tmp_path("cli_bad.json");
  iotest::write_bytes(bad, R"({"model": {"gated_rccb": {"modalty": "mono-gated"}}})");
  r = run(cli, "config --check '" + bad + "'");
  CHECK(r.status == 1);
  CHECK(r.out.empty());
  CHECK(r.err.find(bad + ": model.gated_rccb.modalty: unknown key (did you mean modality?)") != std::string::npos);
  r = run(cli, "config --check '" + iotest::tmp_path("missing.json") + "'");
  CHECK(r.status == 1);
  CHECK(r.err.find("missing.json") != std::string::npos);
  r = run(cli, "config");
  CHECK(r.status != 0);
  CHECK(r.err.find("--preset") != std::string::npos);
}
