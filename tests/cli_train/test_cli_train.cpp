// `gatedrccb train` (examples/gatedrccb/cmd_train.cpp) end to end on a tiny simulated dataset (`gatedrccb simulate
// --scale 0.1 --frames 4`): the `cpu` and `crestereo` presets for 2 steps write config.json, command.txt, train.csv
// (a header + 2 lines), a checkpoint (last.safetensors + last.json + ckpt-000002.*) and loss_curves.png; `--resume
// --steps 3` continues to step 3 (train.csv: 3 lines); a second fresh run into the same --out, an unknown preset and
// a changed configuration on resume are refused with a message.
// The program is looked up next to this test's build folder (<build>/examples/gatedrccb), or at $GATEDRCCB_CLI;
// where the build has no CLI target the cases are skipped with a message, where it has one not built yet they fail.
#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include <gatedrccb/io/atomic_file.hpp>

#include "cli_run.hpp"

namespace fs = std::filesystem;

namespace {

using clitest::contains;
using clitest::Run;

std::string tmp(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("gatedrccb_cli_train_" + std::to_string(::getpid())) / name;
  fs::create_directories(p.parent_path());
  return p.string();
}

Run run(const std::string& cli, const std::string& args) { return clitest::run_cli(cli, args); }

size_t csv_lines(const std::string& path) { return gatedrccb::io::read_text_lines(path).size(); }

}  // namespace

TEST_CASE("gatedrccb train: cpu and crestereo presets, 2 steps, then --resume --steps 3") {
  GATEDRCCB_CLI_OR_SKIP(cli);
  const std::string data = tmp("data");
  REQUIRE(run(cli, "simulate --out '" + data + "' --scale 0.1 --frames 4 --quiet").status == 0);

  for (const std::string preset : {"cpu", "crestereo"}) {
    CAPTURE(preset);
    const std::string out = tmp("run-" + preset);
    const std::string base = "train --dataset '" + data + "' --config " + preset + " --out '" + out + "' --threads 2";
    const Run r1 = run(cli, base + " --steps 2");
    REQUIRE_MESSAGE(r1.status == 0, r1.err);
    CHECK(contains(r1.err, "train"));
    CHECK(csv_lines(out + "/train.csv") == 3);
    CHECK(contains(gatedrccb::io::read_text_lines(out + "/train.csv")[0], "step,loss,"));
    for (const char* f : {"/config.json", "/command.txt", "/last.safetensors", "/last.json", "/last.optim.safetensors",
                          "/last.state.json", "/ckpt-000002.safetensors", "/loss_curves.png"})
      CHECK_MESSAGE(fs::is_regular_file(out + f), f);
    // The validation split of 4 frames is empty: one line says so.
    CHECK(contains(r1.err, "no validation"));

    const Run again = run(cli, base + " --steps 2");
    CHECK(again.status != 0);
    CHECK(contains(again.err, "--resume"));

    const Run r2 = run(cli, base + " --resume --steps 3");
    REQUIRE_MESSAGE(r2.status == 0, r2.err);
    CHECK(contains(r2.err, "resumed"));
    CHECK(csv_lines(out + "/train.csv") == 4);
    CHECK(fs::is_regular_file(out + "/ckpt-000003.state.json"));
    CHECK(csv_lines(out + "/command.txt") == 2);
  }

  // A changed configuration on resume, and an unknown preset.
  const std::string out = tmp("run-cpu");
  const Run changed = run(cli, "train --dataset '" + data + "' --config paper --out '" + out + "' --resume --steps 4");
  CHECK(changed.status != 0);
  CHECK(contains(changed.err, "differs"));
  const Run unknown = run(cli, "train --dataset '" + data + "' --config nosuch --out '" + tmp("x") + "'");
  CHECK(unknown.status != 0);
  CHECK(contains(unknown.err, "neither a preset"));
}
