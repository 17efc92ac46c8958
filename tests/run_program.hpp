// Running real programs from tests: a shell command line with its standard output
// captured, and the owl program of this build.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace d2e_test {

struct ProgramResult {
  int rc = -1;      // exit code; -1 if the program did not exit normally
  std::string out;  // standard output (append 2>&1 to the command for stderr too)
};

inline ProgramResult run_program(const std::string& command) {
  ProgramResult r;
  FILE* p = popen(command.c_str(), "r");
  if (!p) return r;
  std::array<char, 65536> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  int st = pclose(p);
  r.rc = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

inline std::string owl_program() { return std::string(D2E_BINARY_DIR) + "/apps/owl/owl"; }

// owl ARGS, with stderr merged into the output.
inline ProgramResult run_owl(const std::string& args) { return run_program(owl_program() + " " + args + " 2>&1"); }

}  // namespace d2e_test
