#pragma once

#include <array>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/error.h"
#include "handeye/core/motion.h"

namespace handeye::vision {

/// The reference ("peer") solvers handeyed is compared with: the five methods of OpenCV's
/// cv::calibrateHandEye and ViSP's vpHandEyeCalibration::calibrate.
///
/// They all solve A X = X B (docs/architecture.md, "Frames and units") from absolute poses.
/// OpenCV is given R_gripper2base, t_gripper2base = the hand pose (T_base_ee eye-in-hand,
/// T_ee_base eye-to-hand, see core::HandPose) and R_target2cam, t_target2cam = T_cam_ref, and
/// returns cam2gripper = X. ViSP is given rMe = the hand pose, cMo = T_cam_ref and returns
/// eMc = X.
/// So one call serves both setups: X = T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand).
enum class PeerMethod {
  kTsai,        ///< OpenCV CALIB_HAND_EYE_TSAI (Tsai and Lenz 1989)
  kPark,        ///< OpenCV CALIB_HAND_EYE_PARK (Park and Martin 1994)
  kHoraud,      ///< OpenCV CALIB_HAND_EYE_HORAUD (Horaud and Dornaika 1995)
  kAndreff,     ///< OpenCV CALIB_HAND_EYE_ANDREFF (Andreff, Horaud and Espiau 1999: the seed)
  kDaniilidis,  ///< OpenCV CALIB_HAND_EYE_DANIILIDIS (dual quaternions, 1999)
  kVisp,        ///< ViSP: best of Tsai / Procrustes linear solutions, refined by VVS
};

/// The methods of cv::calibrateHandEye, in the order of cv::HandEyeCalibrationMethod.
inline constexpr std::array<PeerMethod, 5> kOpenCvMethods = {
    PeerMethod::kTsai, PeerMethod::kPark, PeerMethod::kHoraud, PeerMethod::kAndreff,
    PeerMethod::kDaniilidis};

/// The methods by name. The names are inline, so that a command line can parse --method
/// without the library that solves.
inline constexpr std::array<std::pair<PeerMethod, const char*>, 6> kPeerMethodNames = {{
    {PeerMethod::kTsai, "tsai"},
    {PeerMethod::kPark, "park"},
    {PeerMethod::kHoraud, "horaud"},
    {PeerMethod::kAndreff, "andreff"},
    {PeerMethod::kDaniilidis, "daniilidis"},
    {PeerMethod::kVisp, "visp"},
}};

/// Lower-case name of a method: "tsai", "park", "horaud", "andreff", "daniilidis", "visp".
inline const char* ToString(PeerMethod method) {
  for (const auto& [m, name] : kPeerMethodNames) {
    if (m == method) return name;
  }
  return "unknown";
}

/// Inverse of ToString. Throws std::invalid_argument naming the value and the accepted names.
inline PeerMethod ParsePeerMethod(const std::string& name) {
  for (const auto& [m, n] : kPeerMethodNames) {
    if (name == n) return m;
  }
  std::string accepted;
  for (const auto& entry : kPeerMethodNames) {
    accepted += accepted.empty() ? "" : ", ";
    accepted += entry.second;
  }
  throw std::invalid_argument("unknown peer method '" + name + "' (expected one of " + accepted +
                              ")");
}

/// Outcome of one peer solve.
struct PeerResult {
  bool ok = false;
  /// Why it failed: the library's exception or status, or a non-finite output. Empty on success.
  std::string message;
  /// T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand). Meaningful only when ok; on failure
  /// it holds the library's finite output when there was one (for diagnostics), else identity.
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
};

/// Solves for X with the given peer on absolute stations (see PeerMethod for the
/// conventions). Never throws on the libraries' account: their assertions and exceptions,
/// a non-zero ViSP status and a non-finite or non-orthonormal result come back as ok = false
/// with a one-line message. A station with a non-finite pose is refused up front, and so is
/// ViSP input that would abort the process (fewer than 2 stations). Both libraries want at
/// least 3 stations with rotations about two axes; what they do otherwise (often a wrong
/// result with ok = true) is documented in test/vision/peer_solvers_test.cpp. ViSP's
/// diagnostics on standard output are captured, serialised by a mutex, rather than printed.
PeerResult SolveWithPeer(PeerMethod method, core::Setup setup,
                         const std::vector<core::Station>& stations);

// The PyPI OpenCV harness (scripts/peer_opencv.py): the same five methods in the current
// OpenCV release, fed the same stations through a text file.
//
// Input, whitespace separated, '#' starts a comment line:
//   <trial_id> <setup> <n>          setup 0 = eye-in-hand, 1 = eye-to-hand; trial_id has no blanks
//   n lines of 24 numbers:          R_base_ee (9, row-major) t_base_ee (3, m)
//                                   R_cam_ref (9, row-major) t_cam_ref (3)
// Output, one line per trial and OpenCV method, after a header `# cv2 <version>`:
//   <trial_id> <method> ok r00 r01 r02 r10 r11 r12 r20 r21 r22 tx ty tz
//   <trial_id> <method> fail <message to the end of the line>
// Numbers are written with 17 significant digits, so the data round-trips exactly.

/// One data set for the harness.
struct PeerTrial {
  std::string id;  ///< no whitespace
  core::Setup setup = core::Setup::kEyeInHand;
  std::vector<core::Station> stations;
};

/// One line of the harness output.
struct PeerTrialResult {
  std::string trial_id;
  PeerMethod method = PeerMethod::kTsai;
  PeerResult result;
};

/// Everything the harness wrote.
struct PeerHarnessOutput {
  std::string version;  ///< cv2.__version__ from the header; empty when it had none
  std::vector<PeerTrialResult> results;
};

/// Writes trials in the input format. Throws std::invalid_argument for an empty or blank-
/// containing trial id.
std::string FormatPeerTrials(const std::vector<PeerTrial>& trials);

/// Reads the input format back (for tests and for feeding recorded trials to the C++ peers).
/// Throws Error (ErrorKind::kBadInput) naming the line number and the offending text.
std::vector<PeerTrial> ParsePeerTrials(const std::string& text);

/// Writes results in the output format under a `# cv2 <version>` header.
std::string FormatPeerResults(const PeerHarnessOutput& output);

/// Reads the output format. Throws Error (ErrorKind::kBadInput) naming the line number and
/// text.
PeerHarnessOutput ParsePeerResults(const std::string& text);

/// Where to find the harness.
struct PeerHarnessOptions {
  /// Python interpreter with cv2 and numpy, e.g. the venv of scripts/bench_env.sh.
  std::string python;
  /// Path of scripts/peer_opencv.py.
  std::string script;
};

/// Result of running the harness: ok = false (with the interpreter's stderr or the reason in
/// message) when python or cv2 is unavailable or the output does not parse.
struct PeerHarnessRun {
  bool ok = false;
  std::string message;
  PeerHarnessOutput output;
};

/// Runs `python script input` through popen, the trials written to a temporary file, and
/// parses what it prints. Blocks until the interpreter exits; never throws for a missing or
/// failing interpreter (that is an expected outcome on machines without the venv).
PeerHarnessRun RunPeerHarness(const PeerHarnessOptions& options,
                              const std::vector<PeerTrial>& trials);

}  // namespace handeye::vision
