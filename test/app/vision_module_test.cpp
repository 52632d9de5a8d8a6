// `handeye` and its vision module (src/app/vision_module.h): what runs without the module, and
// the message when a command needs it and it is missing. A copy of the executable in an empty
// directory has no module beside it nor at ../lib/handeye.

#include <filesystem>
#include <string>

#include <catch2/catch.hpp>

#include "support/run_handeye.h"
#include "support/temp_dir.h"

namespace handeye::app {
namespace {

using Catch::Matchers::Contains;
using test::RunResult;
using test::TempDir;

// The executable copied alone into dir/bin.
std::string LoneHandeye(const TempDir& dir) {
  const std::filesystem::path bin = dir.path() / "bin";
  std::filesystem::create_directories(bin);
  std::filesystem::copy_file(HANDEYE_BINARY, bin / "handeye");
  return (bin / "handeye").string();
}

TEST_CASE("handeye --version prints the version", "[cli][module]") {
  const RunResult r = test::Run(HANDEYE_BINARY, "--version");
  INFO(r.output);
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("handeye " HANDEYE_VERSION));
}

TEST_CASE("Without the vision module, pose-file calibration works and the vision commands say "
          "what is missing",
          "[cli][module]") {
  TempDir dir("handeye_module_test");
  const std::string handeye = LoneHandeye(dir);
  REQUIRE(test::Run(handeye, "--version").exit_code == 0);
  const std::string data = dir.Path("data");
  REQUIRE(test::Run(handeye, "generate --out " + data + " --seed 3").exit_code == 0);
  const std::string files =
      "--base-T-ee " + data + "/base_T_ee.tum --cam-T-target " + data + "/cam_T_target.tum";

  SECTION("the estimator's methods need no module") {
    for (const char* method : {"refined", "two-step", "joint"}) {
      const RunResult r = test::Run(handeye, "calibrate " + files + " --method " + method);
      INFO(method << ":\n" << r.output);
      CHECK(r.exit_code == 0);
    }
  }
  SECTION("a reference method names the module and where it was looked for") {
    const RunResult r = test::Run(handeye, "calibrate " + files + " --method tsai");
    INFO(r.output);
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.output, Contains("--method tsai needs the vision module handeye-vision.so"));
    CHECK_THAT(r.output, Contains("/bin/handeye-vision.so: no such file"));
    CHECK_THAT(r.output, Contains("/lib/handeye/handeye-vision.so: no such file"));
  }
  SECTION("an unknown method is still a usage error, without the module") {
    const RunResult r = test::Run(handeye, "calibrate " + files + " --method nonsense");
    INFO(r.output);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains("unknown peer method 'nonsense'"));
  }
  SECTION("synth needs the module") {
    const RunResult r = test::Run(handeye, "synth " + std::string(HANDEYE_SOURCE_DIR) +
                                               "/config/scenarios/ur5e_chessboard.yaml --out " +
                                               dir.Path("synth"));
    INFO(r.output);
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.output, Contains("synth needs the vision module"));
  }
}

}  // namespace
}  // namespace handeye::app
