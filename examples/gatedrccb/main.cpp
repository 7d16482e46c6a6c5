// gatedrccb: one program with subcommands (simulate, eval, fit, ...); `gatedrccb <command> --help` for each.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <gatedrccb/core/error.hpp>
#include <gatedrccb/version.hpp>

#include "commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"gatedrccb " GATEDRCCB_VERSION_STRING ": cross-spectral gated-RCCB stereo depth, simulator and tools"};
  app.set_version_flag("--version", std::string(GATEDRCCB_VERSION_STRING));
  app.require_subcommand(1);
  auto& cmds = gatedrccb_cli::registry();
  std::sort(cmds.begin(), cmds.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
  std::vector<std::pair<CLI::App*, std::function<int()>>> runners;
  for (auto& c : cmds) {
    CLI::App* sub = app.add_subcommand(c.name, c.help);
    runners.emplace_back(sub, c.setup(*sub));
  }
  CLI11_PARSE(app, argc, argv);
  try {
    for (auto& [sub, run] : runners)
      if (sub->parsed()) return run();
  } catch (const gatedrccb::Error& e) {
    std::fprintf(stderr, "gatedrccb: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gatedrccb: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
