// Running the gatedrccb program from a test (the cli_* suites): find it, run it with its output captured.
// The program is looked up next to the test's build folder (<build>/examples/gatedrccb), or at $GATEDRCCB_CLI; where
// the build has no CLI target find_cli returns "" with the reason (the suites skip), where it has one that is not
// built yet the reason says so (the suites fail).
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <sys/wait.h>
#include <unistd.h>

namespace clitest {

inline std::string find_cli(std::string* why) {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("GATEDRCCB_CLI")) return env;
  const fs::path build = fs::canonical("/proc/self/exe").parent_path().parent_path();
  const fs::path exe = build / "examples" / "gatedrccb";
  if (fs::is_regular_file(exe)) return exe.string();
  if (fs::is_directory(build / "examples" / "CMakeFiles" / "gatedrccb_cli.dir")) {
    *why = "the build has the CLI target but " + exe.string() + " is not built (build target gatedrccb_cli)";
    return "";
  }
  *why = "this build has no gatedrccb program (examples off or no CLI11): skipped";
  return "";
}

struct Run {
  int status = -1;
  std::string out, err;
};

inline std::string read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

// Runs `cli args` with standard output and error captured (files in a per-process temporary folder).
inline Run run_cli(const std::string& cli, const std::string& args) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("gatedrccb_cli_run_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string o = (dir / "out.txt").string(), e = (dir / "err.txt").string();
  const std::string cmd = "'" + cli + "' " + args + " > '" + o + "' 2> '" + e + "'";
  const int rc = std::system(cmd.c_str());
  Run r;
  r.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  r.out = read_all(o);
  r.err = read_all(e);
  return r;
}

inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace clitest
