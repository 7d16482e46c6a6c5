// Running the gatedrccb program from a test (the cli_* suites): find it, run it with its output captured.
// The program is looked up next to the test's build folder (<build>/examples/gatedrccb), or at $GATEDRCCB_CLI; where
// the build has no CLI target the suites skip, where it has one that is not built yet they fail
// (GATEDRCCB_CLI_OR_SKIP; the including file includes doctest first).
#pragma once

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <sys/wait.h>
#include <unistd.h>

namespace clitest {

struct CliLookup {
  std::string path;  // the program, or "" when there is none
  bool skip = false;  // no program because the build has no CLI target (the cases are skipped, not failed)
  std::string why;    // the reason when path is empty
};

inline CliLookup find_cli() {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("GATEDRCCB_CLI")) return {env, false, ""};
  const fs::path build = fs::canonical("/proc/self/exe").parent_path().parent_path();
  const fs::path exe = build / "examples" / "gatedrccb";
  if (fs::is_regular_file(exe)) return {exe.string(), false, ""};
  if (fs::is_directory(build / "examples" / "CMakeFiles" / "gatedrccb_cli.dir"))
    return {"", false, "the build has the CLI target but " + exe.string() + " is not built (build target gatedrccb_cli)"};
  return {"", true, "this build has no gatedrccb program (examples off or no CLI11): skipped"};
}

// In a TEST_CASE: declares `const std::string var`, the program; where the build has no CLI target the case ends
// with a message, where it has one that is not built the case fails.
#define GATEDRCCB_CLI_OR_SKIP(var)                          \
  const clitest::CliLookup var##_lookup = clitest::find_cli(); \
  if (var##_lookup.path.empty()) {                          \
    if (var##_lookup.skip) {                                \
      MESSAGE(var##_lookup.why);                            \
      return;                                               \
    }                                                       \
    FAIL(var##_lookup.why);                                 \
  }                                                         \
  const std::string var = var##_lookup.path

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
