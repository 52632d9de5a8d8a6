#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace handeye::io {

/// One problem found in an input: where (file and 1-based line, 0 when it concerns the whole
/// file or has no line) and why.
struct InputProblem {
  std::string path;
  int line = 0;
  std::string reason;
  /// "path:line: reason", or "path: reason" when line is 0.
  std::string ToString() const;
};

/// Bad input at a public boundary (pose files, calibration JSON): carries every problem found,
/// so the user can fix them all at once. what() lists them, one ToString() per line.
class InputError : public std::runtime_error {
 public:
  /// Precondition: problems is not empty.
  explicit InputError(std::vector<InputProblem> problems);
  const std::vector<InputProblem>& problems() const { return problems_; }

 private:
  std::vector<InputProblem> problems_;
};

/// A timestamped rigid transform: the pose of the child frame in the parent frame, exactly as
/// the file stores it (p_parent = T * p_child). Which frames those are is the caller's
/// knowledge; the caller inverts when the user supplied the inverse direction.
struct StampedPose {
  int64_t utime = 0;                                    ///< microseconds
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();  ///< metres
};

enum class PoseFormat {
  kAuto,      ///< see DetectPoseFormat
  kTum,       ///< "timestamp tx ty tz qx qy qz qw", whitespace-separated, seconds and metres
  kCsv,       ///< the same eight fields comma-separated (ETH hand-eye datasets), optional header
  kVispYaml,  ///< printf pattern of ViSP vpPoseVector YAML files, one pose per file
};

/// "auto", "tum", "csv" or "visp-yaml".
const char* ToString(PoseFormat format);

/// The format named by ToString(format); throws std::invalid_argument listing the names.
PoseFormat ParsePoseFormat(const std::string& name);

/// kVispYaml when `path` contains a %d (or %0Nd) conversion; otherwise kCsv when the first
/// line that is neither blank nor a # comment contains a comma; otherwise kTum (also when the
/// file cannot be read: ReadPoseFile then reports that).
PoseFormat DetectPoseFormat(const std::string& path);

/// Reads a pose file (or, for kVispYaml, a numbered set of files), validating everything.
///
/// Text formats (kTum, kCsv): one pose a line, `timestamp tx ty tz qx qy qz qw` with the
/// timestamp in seconds (converted to utime, rounded to the nearest microsecond), translation
/// in metres and a Hamilton quaternion (x, y, z, w). Blank lines and lines starting with # are
/// skipped; in kCsv a first line whose first field is not a number is a header and skipped.
/// Quaternions within 1e-3 of unit norm are renormalised; farther is an error.
///
/// kVispYaml: `path` is a printf pattern such as "dir/pose_fPe_%d.yaml" (%d or %0Nd). Files are
/// read from index 0, or from 1 when index 0 does not exist, upwards until the first missing
/// index; at least one must exist. Each holds a vpPoseVector as vpPoseVector::saveYAML writes
/// it (optional header lines, `rows: 6`, `cols: 1`, then `data:` with six one-element rows
/// [tx], [ty], [tz], [tux], [tuy], [tuz]): translation in metres and the theta-u rotation
/// vector in radians. The files carry no time, so the index is the stamp:
/// utime = index * 1'000'000 (one second per index).
///
/// Throws InputError listing every problem (file, line, reason): unreadable or missing file,
/// no data lines, wrong field count, unparsable or non-finite number, quaternion norm, stamps
/// not strictly increasing, malformed YAML. Nothing is returned unless all of it is valid.
std::vector<StampedPose> ReadPoseFile(const std::string& path,
                                      PoseFormat format = PoseFormat::kAuto);

/// TUM text of `poses` ("timestamp tx ty tz qx qy qz qw", seconds with microsecond digits,
/// metres, 17 significant digits so that ReadPoseFile restores them to the last bit of the
/// translation and within 1e-16 of the rotation), with a leading # comment line.
std::string FormatTum(const std::vector<StampedPose>& poses, const std::string& comment);

}  // namespace handeye::io
