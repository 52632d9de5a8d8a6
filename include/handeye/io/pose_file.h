#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/error.h"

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

/// Bad input at a public boundary (pose files, calibration JSON, scenario files): carries every
/// problem found, so the user can fix them all at once. what() lists them, one ToString() per
/// line; kind() is ErrorKind::kBadInput.
class InputError : public Error {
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

/// Translation components beyond this magnitude, in the file's length unit (metres, or the
/// camera's unit when the scale is unknown), are refused as bad input. Sums of squares of such
/// values (norms, least-squares normal equations) lose every digit of real data beside them;
/// 1e10 keeps a gross outlier of 10^6 m readable, even written in millimetres, so that outlier
/// screening downstream can name it rather than the reader refusing it.
inline constexpr double kMaxAbsTranslation = 1e10;

/// Stamps beyond this magnitude in microseconds (2^62 us, about 146,000 years from 0) are
/// refused as bad input: within it, a stamp fits an int64_t with a factor of two to spare, so
/// that time offsets and differences of the stamps of one recording cannot overflow.
inline constexpr int64_t kMaxAbsUtime = int64_t{1} << 62;

/// What ReadPoseFile accepted without failing the read, for the caller to report.
struct PoseFileStats {
  /// Data rows dropped because they repeat the row kept before them exactly: the same stamp
  /// (after rounding to the microsecond) and the same seven pose numbers as parsed (so 0.5 and
  /// 0.50 are the same).
  int duplicates_dropped = 0;
  /// The 1-based lines of the dropped rows, in file order.
  std::vector<int> duplicate_lines;
  /// Human-readable warnings, one sentence each, each naming the file and the lines, e.g.
  /// "robot.csv: 810 exact duplicate rows dropped (same stamp to the microsecond and same pose
  /// as the row before; first at line 12, repeating line 11)".
  std::vector<std::string> warnings;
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
/// line that is neither blank nor a # comment contains a comma (a UTF-8 byte-order mark at the
/// start of the file is skipped); otherwise kTum (also when the file cannot be read:
/// ReadPoseFile then reports that).
PoseFormat DetectPoseFormat(const std::string& path);

/// Reads a pose file (or, for kVispYaml, a numbered set of files), validating everything.
/// A UTF-8 byte-order mark at the start of a file is skipped; a UTF-16 one is an error.
///
/// Text formats (kTum, kCsv): one pose a line, `timestamp tx ty tz qx qy qz qw` with the
/// timestamp in seconds (any number of decimals, converted exactly from the decimal text to
/// utime, rounded to the nearest microsecond, halves away from zero), translation in metres and
/// a Hamilton quaternion (x, y, z, w). Lines may end in LF or CRLF; blank lines and lines
/// starting with # are skipped; kCsv fields may have spaces around the commas, and a first line
/// whose first field is not a number is a header and skipped (ETH hand-eye datasets:
/// "time, x, y, z, q_x, q_y, q_z, q_w" or "t, x, ..."). Quaternions within 1e-3 of unit norm
/// are renormalised; farther is an error. Stamps strictly increase, with one exception: a row
/// that repeats the row kept before it exactly (the same microsecond stamp and the same parsed
/// numbers) is dropped and counted in `stats`; the same microsecond with a different pose is an
/// error naming both lines.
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
/// no data lines, wrong field count, unparsable or non-finite number, a translation component
/// beyond kMaxAbsTranslation, any other value whose square overflows a double, a stamp beyond
/// kMaxAbsUtime, quaternion norm, stamps not strictly increasing, malformed YAML. Nothing is
/// returned unless all of it is valid.
///
/// `stats`, when not null, receives the rows the read dropped and the warnings to show the
/// user; it is written only when the read succeeds.
std::vector<StampedPose> ReadPoseFile(const std::string& path,
                                      PoseFormat format = PoseFormat::kAuto,
                                      PoseFileStats* stats = nullptr);

/// TUM text of `poses` ("timestamp tx ty tz qx qy qz qw", seconds with microsecond digits,
/// metres, 17 significant digits so that ReadPoseFile restores them to the last bit of the
/// translation and within 1e-16 of the rotation), with a leading # comment line.
std::string FormatTum(const std::vector<StampedPose>& poses, const std::string& comment);

}  // namespace handeye::io
