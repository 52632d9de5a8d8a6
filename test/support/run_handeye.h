#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

#include <catch2/catch.hpp>

namespace handeye::test {

/// Exit code and combined stdout + stderr of one run of a binary.
struct RunResult {
  int exit_code = -1;
  std::string output;
};

/// Runs `binary args` through the shell, capturing both streams.
inline RunResult Run(const std::string& binary, const std::string& args) {
  const std::string command = binary + " " + args + " 2>&1";
  RunResult r;
  FILE* pipe = popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) r.output.append(buffer, n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace handeye::test
