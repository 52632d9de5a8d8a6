// The error vocabulary (handeye/core/error.h): every kind has its own name, an Error carries
// its kind and message, and HANDEYE_CHECK aborts with condition, file:line and message in a
// build with NDEBUG as in one without.

#include "handeye/core/error.h"

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <set>
#include <stdexcept>
#include <string>

#include <catch2/catch.hpp>

#include "support/matchers.h"

namespace handeye {
namespace {

using Catch::Matchers::Contains;

constexpr ErrorKind kAllKinds[] = {ErrorKind::kBadInput,   ErrorKind::kBadOption,
                                   ErrorKind::kIo,         ErrorKind::kBus,
                                   ErrorKind::kKinematics, ErrorKind::kImageDecode,
                                   ErrorKind::kMissingModule};

// What a child process that ran `body` left: its wait status and what it wrote to stderr.
struct ChildRun {
  int status = 0;
  std::string stderr_text;
};

ChildRun RunInChild(void (*body)()) {
  int fds[2];
  REQUIRE(::pipe(fds) == 0);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    // No core file: the abort is the expected outcome, and nothing may be written here.
    const rlimit no_core{0, 0};
    ::setrlimit(RLIMIT_CORE, &no_core);
    ::dup2(fds[1], STDERR_FILENO);
    ::close(fds[0]);
    ::close(fds[1]);
    body();
    ::_exit(0);
  }
  ::close(fds[1]);
  ChildRun run;
  char buffer[512];
  ssize_t n = 0;
  while ((n = ::read(fds[0], buffer, sizeof(buffer))) > 0) {
    run.stderr_text.append(buffer, static_cast<size_t>(n));
  }
  ::close(fds[0]);
  REQUIRE(::waitpid(pid, &run.status, 0) == pid);
  return run;
}

TEST_CASE("Every error kind has its own name", "[error]") {
  std::set<std::string> names;
  for (const ErrorKind kind : kAllKinds) {
    const std::string name = ToString(kind);
    INFO(name);
    CHECK(name != "unknown");
    CHECK(names.insert(name).second);
  }
  CHECK(std::string(ToString(ErrorKind::kBadInput)) == "bad input");
  CHECK(std::string(ToString(ErrorKind::kIo)) == "I/O");
}

TEST_CASE("An Error carries its kind and message and is a std::runtime_error", "[error]") {
  for (const ErrorKind kind : kAllKinds) {
    try {
      throw Error(kind, std::string("what went wrong: ") + ToString(kind));
    } catch (const std::runtime_error& e) {
      const Error* error = dynamic_cast<const Error*>(&e);
      REQUIRE(error != nullptr);
      CHECK(error->kind() == kind);
      CHECK(std::string(e.what()) == std::string("what went wrong: ") + ToString(kind));
    }
  }
  CHECK_THROWS_MATCHES(throw Error(ErrorKind::kBus, "x"), Error,
                       test::HasErrorKind(ErrorKind::kBus));
}

TEST_CASE("HANDEYE_CHECK passes a true condition without evaluating its message", "[error]") {
  int evaluated = 0;
  const auto message = [&evaluated] {
    ++evaluated;
    return std::string("never built");
  };
  HANDEYE_CHECK(1 + 1 == 2, message());
  CHECK(evaluated == 0);
}

TEST_CASE("HANDEYE_CHECK aborts on a false condition, naming it, file:line and the message",
          "[error]") {
#ifdef NDEBUG
  INFO("built with NDEBUG: the check must be on all the same");
#endif
  const ChildRun run = RunInChild([] {
    const int two = 2;
    HANDEYE_CHECK(two + 1 == 4, "arithmetic still works (" + std::to_string(two) + ")");
  });
  INFO(run.stderr_text);
  REQUIRE(WIFSIGNALED(run.status));
  CHECK(WTERMSIG(run.status) == SIGABRT);
  CHECK_THAT(run.stderr_text, Contains("test/core/error_test.cpp:") &&
                                  Contains(": check failed: two + 1 == 4: arithmetic still "
                                           "works (2)"));
}

}  // namespace
}  // namespace handeye
