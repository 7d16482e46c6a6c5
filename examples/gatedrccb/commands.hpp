#pragma once
// Subcommand registry of the `gatedrccb` tool: each cmd_*.cpp defines one static Registrar that adds its
// subcommand to the CLI11 app; main.cpp runs whichever was chosen.
#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace gatedrccb_cli {

struct Command {
  std::string name;
  std::string help;
  // Adds the subcommand's options to `sub` and returns the function that runs it (exit code).
  std::function<std::function<int()>(CLI::App& sub)> setup;
};

inline std::vector<Command>& registry() {
  static std::vector<Command> r;
  return r;
}

struct Registrar {
  explicit Registrar(Command c) { registry().push_back(std::move(c)); }
};

}  // namespace gatedrccb_cli
