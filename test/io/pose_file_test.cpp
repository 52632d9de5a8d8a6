#include "handeye/io/pose_file.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <catch2/catch.hpp>

#include "support/temp_dir.h"

#include "handeye/core/lie.h"
#include "support/matchers.h"

namespace handeye::io {
namespace {

using test::TempDir;

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using test::IsometryNear;

// Values are printed with at most 17 digits and converted once; 1e-12 is far above that.
constexpr double kParseRotTol = 1e-12;
constexpr double kParseTransTol = 1e-12;
// ViSP prints 6 significant digits; the tests compare against the same printed values, so
// only conversion error remains.
constexpr double kVispRotTol = 1e-12;


Eigen::Isometry3d Pose(const Eigen::Vector3d& t, const Eigen::Quaterniond& q) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

InputError ReadFailure(const std::string& path, PoseFormat format) {
  try {
    ReadPoseFile(path, format);
  } catch (const InputError& e) {
    return e;
  }
  FAIL("ReadPoseFile(\"" << path << "\") did not throw InputError");
  return InputError({});
}

// Checks that `error` holds exactly one problem at path:line whose reason contains `reason`,
// and that what() shows it in the "path:line: reason" form (line 0: "path: reason").
void CheckOnlyProblem(const InputError& error, const std::string& path, int line,
                      const std::string& reason) {
  INFO(error.what());
  REQUIRE(error.problems().size() == 1);
  CHECK(error.problems()[0].path == path);
  CHECK(error.problems()[0].line == line);
  const std::string where = line > 0 ? path + ":" + std::to_string(line) + ": " : path + ": ";
  CHECK_THAT(std::string(error.what()), Contains(where) && Contains(reason));
}

std::string VispPoseYaml(const std::string& values_6) {
  // The layout vpArray2D::saveYAML writes, including the space after "data:".
  std::string yaml = "rows: 6\ncols: 1\ndata: \n";
  std::istringstream in(values_6);
  std::string v;
  while (in >> v) yaml += "  - [" + v + "]\n";
  return yaml;
}

// ---------------------------------------------------------------- TUM

TEST_CASE("TUM pose file: poses, stamps, comments and blank lines", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt",
                                     "# timestamp tx ty tz qx qy qz qw\n"
                                     "\n"
                                     "1.0000004 0.1 -0.2 0.3 0 0 0 1\r\n"
                                     "  1.0000006\t1 2 3   0.5 0.5 0.5 0.5\n"
                                     "# a comment between poses\n"
                                     "1403636579.763555 +1e-3 0 -2.5E1 0 0 -1 0");
  const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kTum);
  REQUIRE(poses.size() == 3);
  // Seconds to microseconds, rounded to the nearest.
  CHECK(poses[0].utime == 1'000'000);
  CHECK(poses[1].utime == 1'000'001);
  CHECK(poses[2].utime == 1'403'636'579'763'555);
  CHECK_THAT(poses[0].T, IsometryNear(Pose({0.1, -0.2, 0.3}, Eigen::Quaterniond::Identity()),
                                      kParseRotTol, kParseTransTol));
  CHECK_THAT(poses[1].T, IsometryNear(Pose({1, 2, 3}, Eigen::Quaterniond(0.5, 0.5, 0.5, 0.5)),
                                      kParseRotTol, kParseTransTol));
  CHECK_THAT(poses[2].T, IsometryNear(Pose({1e-3, 0, -25}, Eigen::Quaterniond(0, 0, 0, -1)),
                                      kParseRotTol, kParseTransTol));
  // The same file read with format detection.
  CHECK(DetectPoseFormat(path) == PoseFormat::kTum);
  CHECK(ReadPoseFile(path).size() == 3);
}

TEST_CASE("TUM pose file: quaternions slightly off unit norm are renormalised", "[pose_file]") {
  TempDir dir;
  // Norm 1.0005: within the 1e-3 tolerance.
  const std::string path = dir.Write("poses.txt", "0 0 0 0 0 0 0.6003 0.8004\n");
  const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kTum);
  REQUIRE(poses.size() == 1);
  CHECK(core::IsValidRigid(poses[0].T, 1e-12));
  CHECK_THAT(poses[0].T, IsometryNear(Pose({0, 0, 0}, Eigen::Quaterniond(0.8, 0, 0, 0.6)),
                                      kParseRotTol, kParseTransTol));
}

TEST_CASE("TUM pose file: wrong field count", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 2,
                   "expected 8 fields (timestamp tx ty tz qx qy qz qw), found 7");
}

TEST_CASE("TUM pose file: unparsable number", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "0 0 0 0 0 0 0 1\n1 0 0.5x 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 2,
                   "field ty: cannot parse '0.5x' as a number");
}

TEST_CASE("TUM pose file: NaN", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "0 nan 0 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 1,
                   "field tx: 'nan' is not a finite number");
}

TEST_CASE("TUM pose file: infinity", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "0 0 0 0 0 0 0 1\n\ninf 0 0 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 3,
                   "field timestamp: 'inf' is not a finite number");
}

TEST_CASE("TUM pose file: quaternion norm far from 1", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "0 0 0 0 0 0 0 0.9\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 1,
                   "quaternion (qx qy qz qw) has norm 0.9");
}

TEST_CASE("TUM pose file: zero quaternion", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "0 0 0 0 0 0 0 0\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 1,
                   "quaternion (qx qy qz qw) has norm 0");
}

TEST_CASE("TUM pose file: unsorted stamps", "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("poses.txt", "1.0 0 0 0 0 0 0 1\n# gap\n0.5 0 0 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 3,
                   "timestamps not sorted: 0.5 s is earlier than 1.0 s on line 1");
}

TEST_CASE("TUM pose file: duplicate stamps, also after rounding to microseconds",
          "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("poses.txt", "1.0000001 0 0 0 0 0 0 1\n1.0000002 0 0 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 2,
                   "duplicate timestamp 1.0000002 s (same microsecond as 1.0000001 s on line 1)");
}

TEST_CASE("TUM pose file: no data lines", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", "# only a comment\n\n   \n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 0, "no data lines (empty file)");
  const std::string empty = dir.Write("empty.txt", "");
  CheckOnlyProblem(ReadFailure(empty, PoseFormat::kAuto), empty, 0, "no data lines");
}

TEST_CASE("Pose file: missing file", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Path("does_not_exist.txt");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kAuto), path, 0,
                   "cannot open: No such file or directory");
}

TEST_CASE("Pose file: a directory is not readable as a pose file", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Path("subdir");
  fs::create_directories(path);
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 0, "is a directory");
}

TEST_CASE("TUM pose file: every problem is reported at once, in line order", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt",
                                     "0 0 0 0 0 0 0 1\n"
                                     "1 0 0 0 0 0 1\n"          // 7 fields
                                     "2 a 0 0 0 0 0 b\n"        // two bad numbers
                                     "3 0 0 0 0 0 0 2\n"        // norm 2
                                     "-0.5 0 0 0 0 0 0 1\n"     // before line 1
                                     "4 0 0 0 0 0 0 1\n");      // fine
  const InputError error = ReadFailure(path, PoseFormat::kTum);
  INFO(error.what());
  REQUIRE(error.problems().size() == 5);
  const int lines[] = {2, 3, 3, 4, 5};
  for (size_t k = 0; k < 5; ++k) CHECK(error.problems()[k].line == lines[k]);
  const std::string what = error.what();
  CHECK_THAT(what, Contains(path + ":2: expected 8 fields"));
  CHECK_THAT(what, Contains(path + ":3: field tx: cannot parse 'a'"));
  CHECK_THAT(what, Contains(path + ":3: field qw: cannot parse 'b'"));
  CHECK_THAT(what, Contains(path + ":4: quaternion (qx qy qz qw) has norm 2"));
  CHECK_THAT(what, Contains(path + ":5: timestamps not sorted"));
  // One problem a line.
  CHECK(std::count(what.begin(), what.end(), '\n') == 4);
}

// ---------------------------------------------------------------- CSV

TEST_CASE("CSV pose file with the ETH header line", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.csv",
                                     "t, x, y, z, q_x, q_y, q_z, q_w\n"
                                     "# comment\n"
                                     "1.5, 0.1, 0.2, 0.3, 0, 0, 0, 1\n"
                                     "2.5,1,2,3,0.5,0.5,0.5,0.5\n");
  CHECK(DetectPoseFormat(path) == PoseFormat::kCsv);
  const std::vector<StampedPose> poses = ReadPoseFile(path);
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].utime == 1'500'000);
  CHECK(poses[1].utime == 2'500'000);
  CHECK_THAT(poses[0].T, IsometryNear(Pose({0.1, 0.2, 0.3}, Eigen::Quaterniond::Identity()),
                                      kParseRotTol, kParseTransTol));
  CHECK_THAT(poses[1].T, IsometryNear(Pose({1, 2, 3}, Eigen::Quaterniond(0.5, 0.5, 0.5, 0.5)),
                                      kParseRotTol, kParseTransTol));
}

TEST_CASE("CSV pose file without a header", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.csv", "0,0,0,0,0,0,0,1\n1,0,0,1,0,0,0,1\n");
  const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kCsv);
  REQUIRE(poses.size() == 2);
  CHECK(poses[1].utime == 1'000'000);
  CHECK(poses[1].T.translation().z() == 1.0);
}

TEST_CASE("CSV pose file: wrong field count", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.csv", "t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1,\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kCsv), path, 2, "found 9");
}

TEST_CASE("CSV pose file: empty field", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.csv", "0,0,,0,0,0,0,1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kCsv), path, 1,
                   "field ty: cannot parse '' as a number");
}

TEST_CASE("CSV pose file: a header only has no data lines", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.csv", "t, x, y, z, q_x, q_y, q_z, q_w\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kCsv), path, 0, "no data lines");
}

TEST_CASE("CSV pose file: only the first line may be a header", "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("poses.csv", "t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\nt,x,y,z,qx,qy,qz,qw\n");
  const InputError error = ReadFailure(path, PoseFormat::kCsv);
  INFO(error.what());
  CHECK(error.problems().size() == 8);
  CHECK_THAT(std::string(error.what()),
             Contains(path + ":3: field timestamp: cannot parse 't' as a number"));
}

// ---------------------------------------------------------------- ViSP YAML

TEST_CASE("ViSP pose files numbered from 1, as the ViSP hand-eye tutorial writes them",
          "[pose_file]") {
  TempDir dir;
  dir.Write("pose_fPe_1.yaml",
            VispPoseYaml("0.400422 -0.0262847 0.365594 3.12734 -0.0857978 -0.0168582"));
  dir.Write("pose_fPe_2.yaml", VispPoseYaml("0.1 0.2 0.3 0 0 0"));
  dir.Write("pose_fPe_3.yaml", VispPoseYaml("-1 0 2.5e-1 0 1.5707963267948966 0"));
  // Not read: index 4 is missing, so the sequence ends at 3.
  dir.Write("pose_fPe_5.yaml", VispPoseYaml("0 0 0 0 0 0"));
  const std::string pattern = dir.Path("pose_fPe_%d.yaml");
  CHECK(DetectPoseFormat(pattern) == PoseFormat::kVispYaml);

  const std::vector<StampedPose> poses = ReadPoseFile(pattern);
  REQUIRE(poses.size() == 3);
  // The index is the stamp, one second per index.
  CHECK(poses[0].utime == 1'000'000);
  CHECK(poses[1].utime == 2'000'000);
  CHECK(poses[2].utime == 3'000'000);
  const Eigen::Vector3d tu(3.12734, -0.0857978, -0.0168582);
  Eigen::Isometry3d expected = Eigen::Isometry3d::Identity();
  expected.linear() = Eigen::AngleAxisd(tu.norm(), tu.normalized()).toRotationMatrix();
  expected.translation() = Eigen::Vector3d(0.400422, -0.0262847, 0.365594);
  CHECK_THAT(poses[0].T, IsometryNear(expected, kVispRotTol, kParseTransTol));
  expected.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  expected.translation() = Eigen::Vector3d(-1, 0, 0.25);
  CHECK_THAT(poses[2].T, IsometryNear(expected, kVispRotTol, kParseTransTol));
}

TEST_CASE("ViSP pose files numbered from 0 with a header and a zero-padded pattern",
          "[pose_file]") {
  TempDir dir;
  // saveYAML copies a user header before rows:; a comment is valid YAML too.
  dir.Write("cPo_000.yaml", "# saved by vpPoseVector::saveYAML\nexample: header\n" +
                                VispPoseYaml("0 0 1 0 0 0"));
  dir.Write("cPo_001.yaml", VispPoseYaml("0 0 2 0 0 0"));
  const std::vector<StampedPose> poses =
      ReadPoseFile(dir.Path("cPo_%03d.yaml"), PoseFormat::kVispYaml);
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].utime == 0);
  CHECK(poses[1].utime == 1'000'000);
  CHECK(poses[1].T.translation().z() == 2.0);
}

TEST_CASE("ViSP pose files: no file matches the pattern", "[pose_file]") {
  TempDir dir;
  const std::string pattern = dir.Path("pose_fPe_%d.yaml");
  CheckOnlyProblem(ReadFailure(pattern, PoseFormat::kAuto), pattern, 0,
                   "no file matches the pattern (looked for " + dir.Path("pose_fPe_0.yaml") +
                       " and " + dir.Path("pose_fPe_1.yaml") + ")");
}

TEST_CASE("ViSP pose files: a pattern needs exactly one %d", "[pose_file]") {
  TempDir dir;
  const std::string pattern = dir.Path("pose_%d_%d.yaml");
  CheckOnlyProblem(ReadFailure(pattern, PoseFormat::kVispYaml), pattern, 0,
                   "needs exactly one %d");
  const std::string no_conversion = dir.Path("pose.yaml");
  CheckOnlyProblem(ReadFailure(no_conversion, PoseFormat::kVispYaml), no_conversion, 0,
                   "needs exactly one %d");
}

TEST_CASE("ViSP pose files: wrong number of data rows", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", VispPoseYaml("0 0 0 0 0"));
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 4,
                   "data: expected 6 rows [tx], [ty], [tz], [tux], [tuy], [tuz], found 5 rows");
}

TEST_CASE("ViSP pose files: unparsable value", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", VispPoseYaml("0 0 0 0 zero 0"));
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 8,
                   "data row 5 (tuy): cannot parse 'zero' as a number");
}

TEST_CASE("ViSP pose files: non-finite value", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", VispPoseYaml("0 nan 0 0 0 0"));
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 5,
                   "data row 2 (ty): 'nan' is not a finite number");
}

TEST_CASE("ViSP pose files: a row with two values", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml",
                                     "rows: 6\ncols: 1\ndata:\n  - [0]\n  - [0, 1]\n  - [0]\n"
                                     "  - [0]\n  - [0]\n  - [0]\n");
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 5,
                   "data row 2 (ty): expected one value, found 2");
}

TEST_CASE("ViSP pose files: rows and cols must describe a 6x1 array", "[pose_file]") {
  TempDir dir;
  std::string yaml = VispPoseYaml("0 0 0 0 0 0");
  yaml.replace(yaml.find("rows: 6"), 7, "rows: 4");
  const std::string path = dir.Write("p_0.yaml", yaml);
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 1,
                   "rows: expected 6 for a vpPoseVector");
}

TEST_CASE("ViSP pose files: missing data key", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", "rows: 6\ncols: 1\n");
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 1,
                   "expected a ViSP vpPoseVector with a data: key");
}

TEST_CASE("ViSP pose files: invalid YAML", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", "rows: 6\ncols: 1\ndata:\n  - [0\n  - [0]\n");
  const InputError error = ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml);
  INFO(error.what());
  REQUIRE(error.problems().size() == 1);
  CHECK(error.problems()[0].path == path);
  CHECK(error.problems()[0].line >= 4);
  CHECK_THAT(std::string(error.what()), Contains(path + ":") && Contains("invalid YAML"));
}

TEST_CASE("ViSP pose files: empty file", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", "");
  CheckOnlyProblem(ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml), path, 0,
                   "empty file");
}

TEST_CASE("ViSP pose files: problems in several files are reported together", "[pose_file]") {
  TempDir dir;
  dir.Write("p_1.yaml", VispPoseYaml("0 0 0 0 0 0"));
  const std::string bad2 = dir.Write("p_2.yaml", VispPoseYaml("0 0 0 0 0 x"));
  dir.Write("p_3.yaml", VispPoseYaml("0 0 0 0 0 0"));
  const std::string bad4 = dir.Write("p_4.yaml", VispPoseYaml("0 0 0"));
  const InputError error = ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kAuto);
  INFO(error.what());
  REQUIRE(error.problems().size() == 2);
  CHECK_THAT(std::string(error.what()),
             Contains(bad2 + ":9: data row 6 (tuz)") && Contains(bad4 + ":4: data: expected 6"));
}

// ---------------------------------------------------------------- formats

TEST_CASE("Pose format names round trip and unknown names are rejected", "[pose_file]") {
  for (PoseFormat f : {PoseFormat::kAuto, PoseFormat::kTum, PoseFormat::kCsv,
                       PoseFormat::kVispYaml}) {
    CHECK(ParsePoseFormat(ToString(f)) == f);
  }
  CHECK_THROWS_WITH(ParsePoseFormat("kitti"),
                    Contains("'kitti'") && Contains("auto, tum, csv or visp-yaml"));
}

TEST_CASE("InputProblem formats with and without a line", "[pose_file]") {
  CHECK(InputProblem{"a.txt", 3, "bad"}.ToString() == "a.txt:3: bad");
  CHECK(InputProblem{"a.txt", 0, "bad"}.ToString() == "a.txt: bad");
}

}  // namespace
}  // namespace handeye::io
