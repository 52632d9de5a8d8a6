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

TEST_CASE("InputError is an Error of kind bad input that keeps every problem", "[pose_file]") {
  const InputError error({{"a.tum", 2, "not finite"}, {"b.tum", 0, "cannot open"}});
  const Error& base = error;
  CHECK(base.kind() == ErrorKind::kBadInput);
  REQUIRE(error.problems().size() == 2);
  CHECK(error.problems()[1].path == "b.tum");
  CHECK(std::string(base.what()) == "a.tum:2: not finite\nb.tum: cannot open");
  TempDir dir;
  CHECK_THROWS_MATCHES(ReadPoseFile(dir.Path("absent.tum"), PoseFormat::kTum), Error,
                       test::HasErrorKind(ErrorKind::kBadInput));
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

TEST_CASE("TUM pose file: the same microsecond with a different pose names both lines",
          "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("poses.txt", "2.5 0 0 0 0 0 0 1\n# comment\n2.5 0 0 0.001 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 3,
                   "duplicate timestamp 2.5 s with a different pose (same microsecond as 2.5 s "
                   "on line 1)");
}

TEST_CASE("TUM pose file: rows 0.4 us apart share a microsecond: one kept when the pose is the "
          "same, refused when it differs",
          "[pose_file]") {
  TempDir dir;
  SECTION("same pose: the second row is dropped as a duplicate") {
    const std::string path =
        dir.Write("poses.txt", "1.0000000 0 0 1 0 0 0 1\n1.0000004 0 0 1 0 0 0 1\n");
    PoseFileStats stats;
    const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kTum, &stats);
    REQUIRE(poses.size() == 1);
    CHECK(poses[0].utime == 1'000'000);
    CHECK(stats.duplicates_dropped == 1);
    CHECK(stats.duplicate_lines == std::vector<int>{2});
  }
  SECTION("different pose: an error naming both lines") {
    const std::string path =
        dir.Write("poses.txt", "1.0000000 0 0 1 0 0 0 1\n1.0000004 0 0 2 0 0 0 1\n");
    CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 2,
                     "duplicate timestamp 1.0000004 s with a different pose (same microsecond "
                     "as 1.0000000 s on line 1)");
  }
}

TEST_CASE("Pose file: exact duplicate rows are dropped, counted and reported in one warning",
          "[pose_file]") {
  TempDir dir;
  // Lines 3, 5 and 6 repeat the row kept before them; 0.10 and 0.1, 0.0 and 0 parse the same.
  const std::string path = dir.Write("robot.csv",
                                     "time, x, y, z, q_x, q_y, q_z, q_w\n"
                                     "0.5, 0.1, 0.2, 0.3, 0, 0, 0, 1\n"
                                     "0.5, 0.10, 0.2, 0.30, 0.0, 0, 0, 1.0\n"
                                     "1.0, 0.4, 0.5, 0.6, 0, 0, 1, 0\n"
                                     "1.000000, 0.4, 0.5, 0.6, 0, 0, 1, 0\n"
                                     "1.0, 0.4, 0.5, 0.6, 0, 0, 1, 0\n"
                                     "1.5, 0.7, 0.8, 0.9, 0, 0, 0, 1\n");
  PoseFileStats stats;
  stats.warnings.push_back("left over from an earlier read");
  const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kAuto, &stats);
  REQUIRE(poses.size() == 3);
  CHECK(poses[0].utime == 500'000);
  CHECK(poses[1].utime == 1'000'000);
  CHECK(poses[2].utime == 1'500'000);
  CHECK(stats.duplicates_dropped == 3);
  CHECK(stats.duplicate_lines == std::vector<int>{3, 5, 6});
  REQUIRE(stats.warnings.size() == 1);
  CHECK(stats.warnings[0] == path +
                                 ": 3 exact duplicate rows dropped (same stamp to the "
                                 "microsecond and same pose as the row before; first at line 3, "
                                 "repeating line 2)");
  // Without stats the read is the same.
  CHECK(ReadPoseFile(path).size() == 3);
}

TEST_CASE("Pose file: one duplicate row is reported in the singular, none with no warning",
          "[pose_file]") {
  TempDir dir;
  const std::string one =
      dir.Write("one.txt", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n\n1 0 0 0 0 0 0 1\n");
  PoseFileStats stats;
  CHECK(ReadPoseFile(one, PoseFormat::kTum, &stats).size() == 2);
  REQUIRE(stats.warnings.size() == 1);
  CHECK(stats.warnings[0] == one +
                                 ": 1 exact duplicate row dropped (same stamp to the microsecond "
                                 "and same pose as the row before; line 4, repeating line 2)");

  const std::string none = dir.Write("none.txt", "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
  CHECK(ReadPoseFile(none, PoseFormat::kTum, &stats).size() == 2);
  CHECK(stats.duplicates_dropped == 0);
  CHECK(stats.duplicate_lines.empty());
  CHECK(stats.warnings.empty());
}

TEST_CASE("Pose file: a duplicate after a later row is unsorted, not dropped", "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("poses.txt", "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kTum), path, 3,
                   "timestamps not sorted: 1 s is earlier than 2 s on line 2");
}

TEST_CASE("Pose file: translations beyond 1e10 and values whose square overflows are refused "
          "with file and line",
          "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt",
                                     "0 1e308 0 0 0 0 0 1\n"
                                     "1 0 1e200 0 0 0 0 1\n"
                                     "2 0 0 1e11 0 0 0 1\n"
                                     "3 -1.00000001e10 0 0 0 0 0 1\n"
                                     "4 0 0 0 1e200 0 0 1\n"
                                     "5 0 0 0 0 0 0 1\n");
  const InputError error = ReadFailure(path, PoseFormat::kTum);
  INFO(error.what());
  REQUIRE(error.problems().size() == 5);
  for (size_t k = 0; k < 5; ++k) CHECK(error.problems()[k].line == static_cast<int>(k) + 1);
  const std::string what = error.what();
  const std::string bound = "' is beyond the bound of 1e10 on a translation component";
  CHECK_THAT(what, Contains(path + ":1: field tx: '1e308" + bound));
  CHECK_THAT(what, Contains(path + ":2: field ty: '1e200" + bound));
  CHECK_THAT(what, Contains(path + ":3: field tz: '1e11" + bound));
  CHECK_THAT(what, Contains(path + ":4: field tx: '-1.00000001e10" + bound));
  CHECK_THAT(what,
             Contains(path + ":5: field qx: '1e200' is too large (its square overflows a double)"));
}

TEST_CASE("Pose file: translations up to the bound are read, a gross outlier of 1e9 included",
          "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("poses.csv", "0, 1e9, 0, 0, 0, 0, 0, 1\n1, 0, -1e10, 1e10, 0, 0, 0, 1\n");
  const std::vector<StampedPose> poses = ReadPoseFile(path);
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].T.translation().x() == 1e9);
  CHECK(poses[1].T.translation().y() == -kMaxAbsTranslation);
  CHECK(poses[1].T.translation().z() == kMaxAbsTranslation);
}

TEST_CASE("Pose file: stamps beyond 2^62 us are refused with file and line", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt",
                                     "-1e13 0 0 0 0 0 0 1\n"
                                     "1e300 0 0 0 0 0 0 1\n"
                                     "4611686018427.387905 0 0 0 0 0 0 1\n"
                                     "9223372036854.775808 0 0 0 0 0 0 1\n");
  const InputError error = ReadFailure(path, PoseFormat::kTum);
  INFO(error.what());
  REQUIRE(error.problems().size() == 4);
  const std::string range = "' s is out of range (beyond 2^62 us, about 146,000 years, from 0)";
  const std::string what = error.what();
  CHECK_THAT(what, Contains(path + ":1: field timestamp: '-1e13" + range));
  CHECK_THAT(what, Contains(path + ":2: field timestamp: '1e300" + range));
  CHECK_THAT(what, Contains(path + ":3: field timestamp: '4611686018427.387905" + range));
  CHECK_THAT(what, Contains(path + ":4: field timestamp: '9223372036854.775808" + range));

  // The bound itself is read.
  const std::string edge = dir.Write("edge.txt",
                                     "-4611686018427.387904 0 0 0 0 0 0 1\n"
                                     "4611686018427.3879044 0 0 0 0 0 0 1\n");
  const std::vector<StampedPose> poses = ReadPoseFile(edge, PoseFormat::kTum);
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].utime == -kMaxAbsUtime);
  CHECK(poses[1].utime == kMaxAbsUtime);
}

TEST_CASE("Pose file: stamps convert exactly from their decimal text, halves away from zero",
          "[pose_file]") {
  const auto [text, utime] = GENERATE(table<std::string, int64_t>({
      {"1500000000.123456789", 1'500'000'000'123'457},
      // Through a double this is ...456.478 us and would round down.
      {"1500000000.1234565", 1'500'000'000'123'457},
      {"1500000000.1234564999", 1'500'000'000'123'456},
      {"2.5e-6", 3},
      {"-2.5e-6", -3},
      {"1.4999995e-6", 1},
      {"0.0000004", 0},
      {"-0.0000004", 0},
      {"15E-1", 1'500'000},
      {"+.5", 500'000},
      {"5.", 5'000'000},
      {"0.001e3", 1'000'000},
      {"000123.000000000000000000001", 123'000'000},
  }));
  INFO("stamp " << text);
  TempDir dir;
  const std::string path = dir.Write("poses.txt", text + " 0 0 0 0 0 0 1\n");
  const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kTum);
  REQUIRE(poses.size() == 1);
  CHECK(poses[0].utime == utime);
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

TEST_CASE("CSV pose file in the ETH hand-eye layout: header, nanosecond stamps, CRLF, spaces "
          "after commas, trailing empty lines",
          "[pose_file]") {
  TempDir dir;
  const std::string path =
      dir.Write("tf_poses_timestamped.csv",
                "time, x, y, z, q_x, q_y, q_z, q_w\r\n"
                "1500000000.123456789, 0.412345678901234567, -0.1, 1.5, 0, 0, 0, 1\r\n"
                "1500000000.223456789, 0.5, -0.2, 1.25, 0.5, 0.5, 0.5, 0.5\r\n"
                "\r\n"
                "  \r\n"
                "\r\n");
  CHECK(DetectPoseFormat(path) == PoseFormat::kCsv);
  PoseFileStats stats;
  const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kAuto, &stats);
  REQUIRE(poses.size() == 2);
  CHECK(stats.warnings.empty());
  CHECK(poses[0].utime == 1'500'000'000'123'457);
  CHECK(poses[1].utime == 1'500'000'000'223'457);
  CHECK_THAT(poses[0].T,
             IsometryNear(Pose({0.412345678901234567, -0.1, 1.5}, Eigen::Quaterniond::Identity()),
                          kParseRotTol, kParseTransTol));
  CHECK_THAT(poses[1].T, IsometryNear(Pose({0.5, -0.2, 1.25},
                                           Eigen::Quaterniond(0.5, 0.5, 0.5, 0.5)),
                                      kParseRotTol, kParseTransTol));
}

TEST_CASE("CSV pose file as ETH's numpy writer saves it: no header, 18 decimals", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write(
      "poses.csv",
      "0.000000000000000000, 0.100000000000000006, 0.000000000000000000, "
      "0.000000000000000000, 0.000000000000000000, 0.000000000000000000, "
      "0.000000000000000000, 1.000000000000000000\n"
      "0.049999999999999996, 0.200000000000000011, 0.000000000000000000, "
      "0.000000000000000000, 0.000000000000000000, 0.000000000000000000, "
      "0.000000000000000000, 1.000000000000000000\n");
  const std::vector<StampedPose> poses = ReadPoseFile(path);
  REQUIRE(poses.size() == 2);
  CHECK(poses[0].utime == 0);
  CHECK(poses[1].utime == 50'000);
  CHECK(poses[1].T.translation().x() == 0.2);
}

TEST_CASE("Pose file: a UTF-8 byte-order mark is skipped in TUM and CSV", "[pose_file]") {
  TempDir dir;
  const std::string bom = "\xEF\xBB\xBF";
  SECTION("TUM starting with a comment") {
    const std::string path =
        dir.Write("poses.txt", bom + "# timestamp tx ty tz qx qy qz qw\r\n0 0 0 1 0 0 0 1\r\n");
    CHECK(DetectPoseFormat(path) == PoseFormat::kTum);
    const std::vector<StampedPose> poses = ReadPoseFile(path);
    REQUIRE(poses.size() == 1);
    CHECK(poses[0].T.translation().z() == 1.0);
  }
  SECTION("TUM starting with a pose") {
    const std::string path = dir.Write("poses.txt", bom + "1.5 0 0 1 0 0 0 1\n");
    const std::vector<StampedPose> poses = ReadPoseFile(path, PoseFormat::kTum);
    REQUIRE(poses.size() == 1);
    CHECK(poses[0].utime == 1'500'000);
  }
  SECTION("CSV starting with a comment") {
    const std::string path =
        dir.Write("poses.csv", bom + "# exported\ntime,x,y,z,q_x,q_y,q_z,q_w\n0,0,0,1,0,0,0,1\n");
    CHECK(DetectPoseFormat(path) == PoseFormat::kCsv);
    CHECK(ReadPoseFile(path).size() == 1);
  }
  SECTION("CSV starting with the header") {
    const std::string path =
        dir.Write("poses.csv", bom + "time, x, y, z, q_x, q_y, q_z, q_w\n0, 0, 0, 1, 0, 0, 0, 1\n");
    CHECK(DetectPoseFormat(path) == PoseFormat::kCsv);
    CHECK(ReadPoseFile(path).size() == 1);
  }
  SECTION("CSV starting with a pose") {
    const std::string path = dir.Write("poses.csv", bom + "2,0,0,1,0,0,0,1\n3,0,0,1,0,0,0,1\n");
    CHECK(DetectPoseFormat(path) == PoseFormat::kCsv);
    const std::vector<StampedPose> poses = ReadPoseFile(path);
    REQUIRE(poses.size() == 2);
    CHECK(poses[0].utime == 2'000'000);
  }
}

TEST_CASE("Pose file: UTF-16 text is refused naming the encoding", "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("poses.txt", std::string("\xFF\xFE" "0\0 \0", 6));
  CheckOnlyProblem(ReadFailure(path, PoseFormat::kAuto), path, 0,
                   "UTF-16 text (byte-order mark FF FE); save the file as UTF-8");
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

TEST_CASE("ViSP pose files: a translation beyond 1e10 and a theta-u whose square overflows",
          "[pose_file]") {
  TempDir dir;
  const std::string path = dir.Write("p_0.yaml", VispPoseYaml("0 1e11 0 0 0 1e200"));
  const InputError error = ReadFailure(dir.Path("p_%d.yaml"), PoseFormat::kVispYaml);
  INFO(error.what());
  REQUIRE(error.problems().size() == 2);
  CHECK_THAT(std::string(error.what()),
             Contains(path + ":5: data row 2 (ty): '1e11' is beyond the bound of 1e10") &&
                 Contains(path + ":9: data row 6 (tuz): '1e200' is too large (its square "
                                 "overflows a double)"));
}

TEST_CASE("ViSP pose files: a UTF-8 byte-order mark is skipped", "[pose_file]") {
  TempDir dir;
  dir.Write("p_0.yaml", "\xEF\xBB\xBF" + VispPoseYaml("0 0 2 0 0 0"));
  PoseFileStats stats;
  stats.duplicates_dropped = 7;
  const std::vector<StampedPose> poses = ReadPoseFile(dir.Path("p_%d.yaml"), PoseFormat::kAuto,
                                                      &stats);
  REQUIRE(poses.size() == 1);
  CHECK(poses[0].T.translation().z() == 2.0);
  CHECK(stats.duplicates_dropped == 0);
  CHECK(stats.warnings.empty());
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
