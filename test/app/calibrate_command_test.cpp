// End-to-end tests of the `handeye` binary: a golden run on generated data, every mode, and
// every kind of bad input (exit 2, with the file and line in the message, nothing written).

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>

#include <catch2/catch.hpp>

#include "handeye/core/synthetic.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/pose_file.h"
#include "support/matchers.h"
#include "support/run_handeye.h"
#include "support/temp_dir.h"

namespace handeye::app {
namespace {

using Catch::Matchers::Contains;
using test::IsometryNear;
using test::TempDir;

using test::RunResult;

RunResult Handeye(const std::string& args) { return test::Run(HANDEYE_BINARY, args); }

io::CalibrationReport ReadReport(const std::string& path) {
  return io::ParseCalibrationJson(test::Slurp(path), path);
}

std::string Files(const TempDir& dir) {
  return "--base-T-ee " + dir.Path("base_T_ee.tum") + " --cam-T-target " +
         dir.Path("cam_T_target.tum");
}

// Writes a family data set (Table 1 cases) as TUM files.
void WriteFamily(const TempDir& dir, const core::FamilyOptions& fo, uint64_t seed) {
  const core::SyntheticDataset data = core::MakeFamilyDataset(fo, seed);
  std::vector<io::StampedPose> robot;
  std::vector<io::StampedPose> camera;
  for (const core::Station& s : data.stations) {
    robot.push_back({s.utime, s.T_base_ee});
    camera.push_back({s.utime, s.T_cam_ref});
  }
  dir.Write("base_T_ee.tum", io::FormatTum(robot, "robot"));
  dir.Write("cam_T_target.tum", io::FormatTum(camera, "camera"));
}

TEST_CASE("Golden run: exact generated data is recovered by every method", "[cli]") {
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string() + " --seed 5 --noise-scale 0").exit_code == 0);
  const io::CalibrationReport truth = ReadReport(dir.Path("truth.json"));
  for (const char* method : {"refined", "two-step", "joint", "tsai", "park", "horaud", "andreff",
                             "daniilidis", "visp"}) {
    const RunResult r =
        Handeye("calibrate " + Files(dir) + " --method " + method + " --output " + dir.Path("out.json"));
    INFO(method << ":\n" << r.output);
    REQUIRE(r.exit_code == 0);
    CHECK_THAT(r.output, Contains("status:      full"));
    const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
    // TUM files carry 17 significant digits; the peers' own accuracy is ~1e-12.
    CHECK_THAT(got.X, IsometryNear(truth.X, 1e-8, 1e-8));
    CHECK(got.motions_used == 105);
    CHECK(got.observability.translation == core::TranslationObservability::kFull);
  }
}

TEST_CASE("Noisy generated data: refined is near the truth, JSON has the documented schema",
          "[cli]") {
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string() + " --seed 9 --stations 20").exit_code == 0);
  const RunResult r = Handeye("calibrate " + Files(dir) + " --output " + dir.Path("out.json"));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const io::CalibrationReport truth = ReadReport(dir.Path("truth.json"));
  const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
  // Protocol noise with 20 stations: tenths of a degree and about a centimetre.
  CHECK_THAT(got.X, IsometryNear(truth.X, 0.01, 0.03));
  CHECK(got.method == "refined");
  CHECK(got.residuals.rotation_deg_rms > 0.0);
  CHECK(got.covariance.diagonal().minCoeff() > 0.0);
  const std::string json = test::Slurp(dir.Path("out.json"));
  for (const char* key : {"\"setup\"", "\"T_ee_cam\"", "\"quaternion_xyzw\"", "\"matrix\"",
                          "\"scale\": null", "\"observability\"", "\"free_axis\": null",
                          "\"conditioning\"", "\"residuals\"", "\"covariance\"", "\"motions\"",
                          "\"method\""}) {
    CHECK_THAT(json, Contains(key));
  }
}

TEST_CASE("Eye-to-hand, unknown scale, consecutive pairs and inverse files", "[cli]") {
  TempDir dir("handeye_cli_test");
  SECTION("eye-to-hand") {
    REQUIRE(Handeye("generate --out " + dir.path().string() + " --noise-scale 0 --setup eye-to-hand").exit_code == 0);
    const RunResult r = Handeye("calibrate " + Files(dir) + " --setup eye-to-hand --pairs consecutive --output " + dir.Path("out.json"));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
    CHECK(got.setup == core::Setup::kEyeToHand);
    CHECK_THAT(test::Slurp(dir.Path("out.json")), Contains("\"T_base_cam\""));
    CHECK_THAT(got.X, IsometryNear(ReadReport(dir.Path("truth.json")).X, 1e-8, 1e-8));
    CHECK(got.motions_used == 14);
  }
  SECTION("unknown scale") {
    REQUIRE(Handeye("generate --out " + dir.path().string() + " --noise-scale 0 --camera-unit 0.2").exit_code == 0);
    const RunResult r = Handeye("calibrate " + Files(dir) + " --scale unknown --output " + dir.Path("out.json"));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
    REQUIRE(got.scale.has_value());
    CHECK(*got.scale == Approx(0.2).epsilon(1e-8));
    CHECK_THAT(got.X, IsometryNear(ReadReport(dir.Path("truth.json")).X, 1e-8, 1e-8));
    CHECK(Handeye("calibrate " + Files(dir) + " --scale unknown --method tsai").exit_code == 2);
  }
  SECTION("inverse files give the same result") {
    REQUIRE(Handeye("generate --out " + dir.path().string() + " --noise-scale 0").exit_code == 0);
    std::vector<io::StampedPose> robot = io::ReadPoseFile(dir.Path("base_T_ee.tum"));
    std::vector<io::StampedPose> camera = io::ReadPoseFile(dir.Path("cam_T_target.tum"));
    for (auto& p : robot) p.T = p.T.inverse();
    for (auto& p : camera) p.T = p.T.inverse();
    // The robot file as CSV with a header line: the TUM text with commas.
    std::string csv = "time,tx,ty,tz,qx,qy,qz,qw\n" + io::FormatTum(robot, "inverse");
    std::replace(csv.begin(), csv.end(), ' ', ',');
    dir.Write("ee_T_base.csv", csv);
    dir.Write("target_T_cam.tum", io::FormatTum(camera, "inverse"));
    const RunResult r = Handeye("calibrate --ee-T-base " + dir.Path("ee_T_base.csv") + " --target-T-cam " +
                                dir.Path("target_T_cam.tum") + " --output " + dir.Path("out.json"));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    CHECK_THAT(ReadReport(dir.Path("out.json")).X, IsometryNear(ReadReport(dir.Path("truth.json")).X, 1e-8, 1e-8));
  }
}

TEST_CASE("Partial calibrations exit 3 and say what is observable", "[cli]") {
  TempDir dir("handeye_cli_test");
  core::FamilyOptions fo;
  fo.stations = 10;
  SECTION("one rotation axis: translation up to a line") {
    fo.family = core::MotionFamily::kSingleAxis;
    WriteFamily(dir, fo, 3);
    const RunResult r = Handeye("calibrate " + Files(dir) + " --output " + dir.Path("out.json"));
    INFO(r.output);
    CHECK(r.exit_code == 3);
    const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
    CHECK(got.observability.translation == core::TranslationObservability::kLine);
    CHECK(std::abs(got.observability.free_axis.dot(fo.axis)) > 1.0 - 1e-9);
    CHECK_THAT(r.output, Contains("free axis"));
  }
  SECTION("pure translations: rotation only") {
    fo.family = core::MotionFamily::kPureTranslation;
    WriteFamily(dir, fo, 3);
    const RunResult r = Handeye("calibrate " + Files(dir) + " --output " + dir.Path("out.json"));
    INFO(r.output);
    CHECK(r.exit_code == 3);
    const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
    CHECK(got.observability.rotation);
    CHECK(got.observability.translation == core::TranslationObservability::kNone);
    CHECK_THAT(r.output, Contains("translation not determined"));
  }
}

// --- Data as real robots produce it ----------------------------------------------------------

// The generated data set with every translation multiplied by `factor` and station `bad`'s
// robot x translation moved by `shift` (in the new unit).
void WriteScaledProtocol(const TempDir& dir, double factor, int bad, double shift) {
  core::ProtocolOptions po;
  po.stations = 15;
  const core::SyntheticDataset data = core::MakeProtocolDataset(po, 11);
  std::vector<io::StampedPose> robot;
  std::vector<io::StampedPose> camera;
  for (size_t i = 0; i < data.stations.size(); ++i) {
    Eigen::Isometry3d H = data.stations[i].T_base_ee;
    Eigen::Isometry3d C = data.stations[i].T_cam_ref;
    H.translation() *= factor;
    C.translation() *= factor;
    if (static_cast<int>(i) == bad) H.translation().x() += shift;
    robot.push_back({data.stations[i].utime, H});
    camera.push_back({data.stations[i].utime, C});
  }
  dir.Write("base_T_ee.tum", io::FormatTum(robot, "robot"));
  dir.Write("cam_T_target.tum", io::FormatTum(camera, "camera"));
}

TEST_CASE("A station with a wrong robot pose is named, left out, and the result stays full",
          "[cli][outliers]") {
  TempDir dir("handeye_cli_test");
  WriteScaledProtocol(dir, 1.0, 6, 1e6);
  const RunResult r = Handeye("calibrate " + Files(dir) + " --output " + dir.Path("out.json"));
  INFO(r.output);
  CHECK(r.exit_code == 0);
  CHECK_THAT(r.output, Contains("station 6 (t = "));
  CHECK_THAT(r.output, Contains("rejected: "));
  const io::CalibrationReport got = ReadReport(dir.Path("out.json"));
  CHECK(got.stations_total == 15);
  CHECK(got.stations_used == 14);
  REQUIRE(got.stations_rejected.size() == 1);
  CHECK(got.stations_rejected[0].index == 6);
  CHECK(got.stations_rejected[0].utime == 6'000'000);
  CHECK(got.noise_estimated);
}

TEST_CASE("Millimetre files give the metre result in millimetres", "[cli][units]") {
  TempDir m("handeye_cli_test");
  TempDir mm("handeye_cli_test");
  WriteScaledProtocol(m, 1.0, -1, 0.0);
  WriteScaledProtocol(mm, 1000.0, -1, 0.0);
  for (const char* method : {"refined", "joint", "two-step"}) {
    INFO(method);
    REQUIRE(Handeye("calibrate " + Files(m) + " --method " + method + " --output " + m.Path("o.json")).exit_code == 0);
    REQUIRE(Handeye("calibrate " + Files(mm) + " --method " + method + " --output " + mm.Path("o.json")).exit_code == 0);
    const io::CalibrationReport a = ReadReport(m.Path("o.json"));
    const io::CalibrationReport b = ReadReport(mm.Path("o.json"));
    CHECK(test::RotationError(a.X, b.X) <= 1e-3 * M_PI / 180.0);
    CHECK((a.X.translation() - b.X.translation() / 1000.0).norm() <= 1e-4 * a.X.translation().norm());
  }
}

TEST_CASE("An absurd translation is bad input with file and line", "[cli][bad-input]") {
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string()).exit_code == 0);
  dir.Write("base_T_ee.tum", "0 0 0 0 0 0 0 1\n1 1e308 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n");
  const RunResult r = Handeye("calibrate " + Files(dir));
  INFO(r.output);
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains(dir.Path("base_T_ee.tum") + ":2"));
}

TEST_CASE("The time offset is auto or a number of seconds, and auto needs pose files", "[cli][bad-input]") {
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string()).exit_code == 0);
  const RunResult bad = Handeye("calibrate " + Files(dir) + " --time-offset soon");
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.output, Contains("--time-offset must be auto or a number"));
  // Fifteen still stations are no continuous stream: the estimator says why it cannot.
  const RunResult few = Handeye("calibrate " + Files(dir) + " --time-offset auto");
  CHECK(few.exit_code == 2);
  CHECK_THAT(few.output, Contains("--time-offset auto: " + dir.Path("base_T_ee.tum")));
}

// --- Bad input -------------------------------------------------------------------------------

struct BadCase {
  const char* name;
  const char* robot_file;   // content of base_T_ee.tum
  const char* expect;       // substring of the message, besides path:line
  int line;                 // expected line in the message (0: none)
};

TEST_CASE("Every kind of bad input exits 2 with file, line and reason, and writes nothing",
          "[cli][bad-input]") {
  const BadCase c = GENERATE(
      BadCase{"NaN", "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n", "finite", 2},
      BadCase{"infinite", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n2 0 inf 0 0 0 0 1\n", "finite", 3},
      BadCase{"quaternion norm", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 2\n2 0 0 0 0 0 0 1\n", "quaternion", 2},
      BadCase{"unsorted", "0 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "not sorted", 3},
      BadCase{"conflicting duplicate", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n1 0.5 0 0 0 0 0 1\n",
              "duplicate", 3},
      BadCase{"field count", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n", "field", 2},
      BadCase{"garbage number", "0 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n2 0 0 0 0 0 0 1\n", "number", 2},
      BadCase{"empty", "# nothing here\n", "no ", 0});
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string()).exit_code == 0);
  dir.Write("base_T_ee.tum", c.robot_file);
  const RunResult r = Handeye("calibrate " + Files(dir) + " --output " + dir.Path("out.json"));
  INFO(c.name << ":\n" << r.output);
  CHECK(r.exit_code == 2);
  const std::string where = dir.Path("base_T_ee.tum") + (c.line > 0 ? ":" + std::to_string(c.line) : "");
  CHECK_THAT(r.output, Contains(where));
  CHECK_THAT(r.output, Contains(c.expect, Catch::CaseSensitive::No));
  CHECK_FALSE(std::filesystem::exists(dir.Path("out.json")));
}

TEST_CASE("Problems of both files are reported together", "[cli][bad-input]") {
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string()).exit_code == 0);
  dir.Write("base_T_ee.tum", "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n");
  dir.Write("cam_T_target.tum", "0 0 0 0 0 0 0 1\n0 0.5 0 0 0 0 0 1\n");
  const RunResult r = Handeye("calibrate " + Files(dir));
  INFO(r.output);
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains(dir.Path("base_T_ee.tum") + ":2"));
  CHECK_THAT(r.output, Contains(dir.Path("cam_T_target.tum") + ":2"));
}

TEST_CASE("Missing files, too few stations and bad options exit 2", "[cli][bad-input]") {
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string()).exit_code == 0);
  SECTION("missing file") {
    const RunResult r = Handeye("calibrate --base-T-ee " + dir.Path("nope.tum") + " --cam-T-target " +
                                dir.Path("cam_T_target.tum"));
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains(dir.Path("nope.tum")));
  }
  SECTION("too few stations") {
    dir.Write("base_T_ee.tum", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
    const RunResult r = Handeye("calibrate " + Files(dir) + " --max-dt 0");
    INFO(r.output);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains("too few stations"));
  }
  SECTION("no overlap in time") {
    const RunResult r = Handeye("calibrate " + Files(dir) + " --time-offset 1000");
    INFO(r.output);
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains("after the last"));
  }
  SECTION("bad option values") {
    CHECK(Handeye("calibrate " + Files(dir) + " --setup sideways").exit_code == 2);
    CHECK(Handeye("calibrate " + Files(dir) + " --method magic").exit_code == 2);
    CHECK(Handeye("calibrate " + Files(dir) + " --pairs some").exit_code == 2);
    CHECK(Handeye("calibrate --cam-T-target " + dir.Path("cam_T_target.tum")).exit_code == 2);
    CHECK(Handeye("calibrate " + Files(dir) + " --ee-T-base " + dir.Path("base_T_ee.tum")).exit_code == 2);
  }
  SECTION("unwritable output") {
    const RunResult r = Handeye("calibrate " + Files(dir) + " --output " + dir.Path("no/such/dir/out.json"));
    CHECK(r.exit_code == 2);
    CHECK_THAT(r.output, Contains("no/such/dir"));
  }
}

// A failure of one kind: the command line for the data set in a directory, and what its
// message must contain.
struct FailureCase {
  const char* kind;
  std::pair<std::string, std::string> (*make)(const TempDir& dir);
};

TEST_CASE("Each kind of failure exits 2 and names the command that failed", "[cli][bad-input]") {
  using Made = std::pair<std::string, std::string>;
  const FailureCase c = GENERATE(
      FailureCase{"bad input, one problem per line",
                  [](const TempDir& dir) -> Made {
                    dir.Write("base_T_ee.tum", "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n");
                    return {"calibrate " + Files(dir), "handeye calibrate: bad input:\n" +
                                                           dir.Path("base_T_ee.tum") + ":2: "};
                  }},
      FailureCase{"bad option",
                  [](const TempDir& dir) -> Made {
                    return {"calibrate " + Files(dir) + " --pairs some",
                            "handeye calibrate: --pairs must be all or consecutive, got 'some'"};
                  }},
      FailureCase{"a value an options struct's Validate() refuses",
                  [](const TempDir& dir) -> Made {
                    return {"calibrate " + Files(dir) + " --robot-rot-noise=-1",
                            "handeye calibrate: refinement.noise.robot_rot_rad must be >= 0"};
                  }},
      FailureCase{"I/O: an output directory that cannot be made",
                  [](const TempDir& dir) -> Made {
                    const std::string path = dir.Write("plain", "x") + "/data";
                    return {"generate --out " + path,
                            "handeye generate: " + path + ": create directory failed"};
                  }},
      FailureCase{"a command line that does not parse", [](const TempDir& dir) -> Made {
                    return {"calibrate " + Files(dir) + " --no-such-option", "--no-such-option"};
                  }});
  TempDir dir("handeye_cli_test");
  REQUIRE(Handeye("generate --out " + dir.path().string()).exit_code == 0);
  const Made made = c.make(dir);
  const RunResult r = Handeye(made.first);
  INFO(c.kind << ":\n" << r.output);
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.output, Contains(made.second));
}

}  // namespace
}  // namespace handeye::app
