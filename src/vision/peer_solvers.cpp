#include "handeye/vision/peer_solvers.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <utility>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <visp3/core/vpException.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/vision/vpHandEyeCalibration.h>

#include "handeye/core/error.h"
#include "handeye/core/lie.h"

namespace handeye::vision {
namespace {

// Every peer builds its rotation from a unit quaternion, an SVD or a polar factor, so it is
// orthonormal to rounding; anything further off is a broken result, not noise.
constexpr double kOrthonormalTol = 1e-6;

// Fewest stations vpHandEyeCalibration::calibrate survives (see SolveVisp).
constexpr size_t kVispMinStations = 2;

// Library messages span several lines (OpenCV's carry the source path and a trailing
// newline); the harness format and log lines want one.
std::string OneLine(const std::string& text) {
  std::string out;
  bool blank = false;
  for (const char c : text) {
    if (c == '\n' || c == '\r' || c == '\t' || c == ' ') {
      blank = !out.empty();
      continue;
    }
    if (blank) out += ' ';
    blank = false;
    out += c;
  }
  return out;
}

// OpenCV's CV_Check messages quote each line with "> "; drop the quoting with the line breaks.
std::string CvMessage(const std::string& err) {
  std::istringstream lines(err);
  std::string line, text;
  while (std::getline(lines, line)) {
    const size_t first = line.find_first_not_of("> \t");
    if (first != std::string::npos) text += line.substr(first) + ' ';
  }
  return OneLine(text);
}

PeerResult Failure(std::string message) {
  PeerResult r;
  r.message = std::move(message);
  return r;
}

// Accepts a library's output as X, or says why not. A finite but broken output is kept in X
// for diagnostics.
PeerResult Accept(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const char* library) {
  PeerResult r;
  if (!R.allFinite() || !t.allFinite()) {
    r.message = std::string(library) + " returned a non-finite result";
    return r;
  }
  r.X.linear() = R;
  r.X.translation() = t;
  if (!core::IsValidRigid(r.X, kOrthonormalTol)) {
    std::ostringstream os;
    os << library << " returned a non-orthonormal rotation (|R^T R - I| = "
       << (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() << ")";
    r.message = os.str();
    return r;
  }
  r.ok = true;
  return r;
}

cv::Mat ToCvMat(const Eigen::Matrix3d& R) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = R(r, c);
  return m;
}

cv::Mat ToCvMat(const Eigen::Vector3d& t) {
  cv::Mat m(3, 1, CV_64F);
  for (int r = 0; r < 3; ++r) m.at<double>(r, 0) = t(r);
  return m;
}

cv::HandEyeCalibrationMethod ToCvMethod(PeerMethod method) {
  switch (method) {
    case PeerMethod::kTsai: return cv::CALIB_HAND_EYE_TSAI;
    case PeerMethod::kPark: return cv::CALIB_HAND_EYE_PARK;
    case PeerMethod::kHoraud: return cv::CALIB_HAND_EYE_HORAUD;
    case PeerMethod::kAndreff: return cv::CALIB_HAND_EYE_ANDREFF;
    case PeerMethod::kDaniilidis: return cv::CALIB_HAND_EYE_DANIILIDIS;
    case PeerMethod::kVisp: break;
  }
  HANDEYE_CHECK(false, std::string("ToCvMethod: ") + ToString(method) + " is not an OpenCV method");
}

PeerResult SolveOpenCv(PeerMethod method, core::Setup setup,
                       const std::vector<core::Station>& stations) {
  std::vector<cv::Mat> R_hand, t_hand, R_cam_ref, t_cam_ref;
  for (const core::Station& s : stations) {
    const Eigen::Isometry3d hand = core::HandPose(setup, s.T_base_ee);
    R_hand.push_back(ToCvMat(Eigen::Matrix3d(hand.linear())));
    t_hand.push_back(ToCvMat(Eigen::Vector3d(hand.translation())));
    R_cam_ref.push_back(ToCvMat(Eigen::Matrix3d(s.T_cam_ref.linear())));
    t_cam_ref.push_back(ToCvMat(Eigen::Vector3d(s.T_cam_ref.translation())));
  }
  cv::Mat R_X, t_X;
  try {
    cv::calibrateHandEye(R_hand, t_hand, R_cam_ref, t_cam_ref, R_X, t_X, ToCvMethod(method));
  } catch (const cv::Exception& e) {
    // e.err is the message without the source path and the function signature of what().
    return Failure("OpenCV " CV_VERSION ": " + CvMessage(e.err));
  } catch (const std::exception& e) {
    return Failure("OpenCV " CV_VERSION ": " + OneLine(e.what()));
  }
  if (R_X.rows != 3 || R_X.cols != 3 || t_X.total() != 3) {
    return Failure("OpenCV returned no result");
  }
  R_X.convertTo(R_X, CV_64F);
  t_X.convertTo(t_X, CV_64F);
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R(r, c) = R_X.at<double>(r, c);
    t(r) = t_X.at<double>(r);
  }
  return Accept(R, t, "OpenCV");
}

vpHomogeneousMatrix ToVisp(const Eigen::Isometry3d& T) {
  vpHomogeneousMatrix M;
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 4; ++c) M[r][c] = T.matrix()(r, c);
  return M;
}

// ViSP 3.5 writes diagnostics ("Rotation and translation after VVS", "Problem in solving
// ...") to standard output with printf and std::cout; in handeyed standard output belongs to
// the CLI. They are captured instead, by pointing file descriptor 1 at a temporary file for
// the duration of the call, and kept for the failure message. The redirection is
// process-wide, hence the mutex; library code elsewhere in handeyed never writes there.
class StdoutCapture {
 public:
  StdoutCapture() {
    std::cout.flush();
    std::fflush(stdout);
    file_ = std::tmpfile();
    saved_ = file_ != nullptr ? dup(STDOUT_FILENO) : -1;
    if (saved_ >= 0 && dup2(fileno(file_), STDOUT_FILENO) < 0) {
      close(saved_);
      saved_ = -1;
    }
  }
  ~StdoutCapture() {
    Restore();
    if (file_ != nullptr) std::fclose(file_);
  }
  StdoutCapture(const StdoutCapture&) = delete;
  StdoutCapture& operator=(const StdoutCapture&) = delete;

  /// Restores standard output and returns what was written meanwhile.
  std::string Finish() {
    Restore();
    std::string text;
    if (file_ == nullptr) return text;
    std::rewind(file_);
    char buf[1024];
    size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof(buf), file_)) > 0) text.append(buf, n);
    return text;
  }

 private:
  void Restore() {
    if (saved_ < 0) return;
    std::cout.flush();
    std::fflush(stdout);
    dup2(saved_, STDOUT_FILENO);
    close(saved_);
    saved_ = -1;
  }

  FILE* file_ = nullptr;
  int saved_ = -1;
};

std::mutex& VispMutex() {
  static std::mutex mutex;
  return mutex;
}

// The lines of ViSP's output that say something went wrong (not its residual report).
std::string VispProblems(const std::string& captured) {
  std::istringstream lines(captured);
  std::string line, problems;
  while (std::getline(lines, line)) {
    if (line.find("Problem") == std::string::npos) continue;
    if (!problems.empty()) problems += "; ";
    problems += OneLine(line);
  }
  return problems;
}

PeerResult SolveVisp(core::Setup setup, const std::vector<core::Station>& stations) {
  // ViSP 3.5 indexes past its empty matrices on fewer than two poses, and GSL's default
  // error handler then aborts the process: refuse here instead.
  if (stations.size() < kVispMinStations) {
    return Failure("ViSP: needs at least " + std::to_string(kVispMinStations) +
                   " stations (got " + std::to_string(stations.size()) + ")");
  }
  std::vector<vpHomogeneousMatrix> cMo, rMe;
  for (const core::Station& s : stations) {
    cMo.push_back(ToVisp(s.T_cam_ref));
    rMe.push_back(ToVisp(core::HandPose(setup, s.T_base_ee)));
  }
  vpHomogeneousMatrix eMc;
  int status = 0;
  std::string captured;
  {
    std::lock_guard<std::mutex> lock(VispMutex());
    StdoutCapture capture;
    try {
      status = vpHandEyeCalibration::calibrate(cMo, rMe, eMc);
    } catch (const vpException& e) {
      return Failure("ViSP: " + OneLine(e.getStringMessage()));
    } catch (const std::exception& e) {
      return Failure("ViSP: " + OneLine(e.what()));
    }
    captured = capture.Finish();
  }
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (unsigned r = 0; r < 3; ++r) {
    for (unsigned c = 0; c < 3; ++c) R(r, c) = eMc[r][c];
    t(r) = eMc[r][3];
  }
  PeerResult result = Accept(R, t, "ViSP");
  if (status != 0) {
    // 1: the VVS refinement did not converge in its 30 iterations; -1: its interaction
    // matrix is rank deficient (eMc then holds the best linear solution).
    std::ostringstream os;
    os << "ViSP: calibrate returned " << status
       << (status == 1 ? " (VVS did not converge)" : " (rank-deficient VVS system)");
    const std::string problems = VispProblems(captured);
    if (!problems.empty()) os << ": " << problems;
    result.ok = false;
    result.message = os.str();
  }
  return result;
}

// Shortest decimal text that reads back to the same double.
void WriteNumber(std::ostream& os, double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  os << buf;
}

void WriteRotationTranslation(std::ostream& os, const Eigen::Isometry3d& T) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      os << ' ';
      WriteNumber(os, T.linear()(r, c));
    }
  for (int r = 0; r < 3; ++r) {
    os << ' ';
    WriteNumber(os, T.translation()(r));
  }
}

// A line of the harness formats, split into blank-separated tokens, with its number for
// error messages. Comment and empty lines are skipped by NextLine.
class LineReader {
 public:
  explicit LineReader(const std::string& text) : in_(text) {}

  /// The next non-comment line's tokens; false at the end. `comment` receives comment lines.
  bool NextLine(std::vector<std::string>* tokens, std::vector<std::string>* comments = nullptr) {
    std::string line;
    while (std::getline(in_, line)) {
      ++number_;
      text_ = line;
      const size_t first = line.find_first_not_of(" \t\r");
      if (first == std::string::npos) continue;
      if (line[first] == '#') {
        if (comments != nullptr) comments->push_back(OneLine(line.substr(first + 1)));
        continue;
      }
      tokens->clear();
      std::istringstream words(line);
      std::string w;
      while (words >> w) tokens->push_back(w);
      return true;
    }
    return false;
  }

  [[noreturn]] void Fail(const std::string& what) const {
    throw Error(ErrorKind::kBadInput,
                "line " + std::to_string(number_) + ": " + what + ": '" + OneLine(text_) + "'");
  }

  double Number(const std::string& token) const {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(token.c_str(), &end);
    if (token.empty() || *end != '\0' || errno == ERANGE) Fail("not a number '" + token + "'");
    return v;
  }

  long Integer(const std::string& token) const {
    char* end = nullptr;
    errno = 0;
    const long v = std::strtol(token.c_str(), &end, 10);
    if (token.empty() || *end != '\0' || errno == ERANGE) Fail("not an integer '" + token + "'");
    return v;
  }

  /// Rotation (9, row-major) and translation (3) from tokens[first, first + 12).
  Eigen::Isometry3d Pose(const std::vector<std::string>& tokens, size_t first) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) T.linear()(r, c) = Number(tokens[first + 3 * r + c]);
    for (int r = 0; r < 3; ++r) T.translation()(r) = Number(tokens[first + 9 + r]);
    return T;
  }

 private:
  std::istringstream in_;
  int number_ = 0;
  std::string text_;
};

// For the shell command of popen: 'text' with embedded quotes escaped.
std::string ShellQuote(const std::string& text) {
  std::string out = "'";
  for (const char c : text) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

// A private temporary directory, removed with its contents on destruction.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "handeye-peer-XXXXXX").string();
    if (mkdtemp(pattern.data()) != nullptr) path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    if (!path_.empty()) std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// The last non-blank line of a file: for a Python traceback, the exception itself.
std::string LastLineOf(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  }
  return OneLine(last);
}

}  // namespace

PeerResult SolveWithPeer(PeerMethod method, core::Setup setup,
                         const std::vector<core::Station>& stations) {
  // OpenCV's Daniilidis turns a NaN in one station into a finite, meaningless X (its SVD does
  // not propagate it), so non-finite input is refused for every peer alike.
  for (size_t i = 0; i < stations.size(); ++i) {
    const core::Station& s = stations[i];
    if (!s.T_base_ee.matrix().allFinite() || !s.T_cam_ref.matrix().allFinite()) {
      return Failure("station " + std::to_string(i) + " has a non-finite pose");
    }
  }
  if (method == PeerMethod::kVisp) return SolveVisp(setup, stations);
  return SolveOpenCv(method, setup, stations);
}

std::string FormatPeerTrials(const std::vector<PeerTrial>& trials) {
  std::ostringstream os;
  os << "# handeye peer trials: <trial_id> <setup 0=eye-in-hand 1=eye-to-hand> <n>, then n lines\n"
     << "# R_base_ee (row-major) t_base_ee R_cam_ref (row-major) t_cam_ref\n";
  for (const PeerTrial& trial : trials) {
    if (trial.id.empty() || trial.id.find_first_of(" \t\r\n") != std::string::npos ||
        trial.id[0] == '#') {
      throw std::invalid_argument("peer trial id '" + trial.id +
                                  "' must be non-empty, without blanks, not starting with '#'");
    }
    os << trial.id << ' ' << (trial.setup == core::Setup::kEyeInHand ? 0 : 1) << ' '
       << trial.stations.size() << '\n';
    for (const core::Station& s : trial.stations) {
      std::ostringstream line;
      WriteRotationTranslation(line, s.T_base_ee);
      WriteRotationTranslation(line, s.T_cam_ref);
      os << line.str().substr(1) << '\n';
    }
  }
  return os.str();
}

std::vector<PeerTrial> ParsePeerTrials(const std::string& text) {
  std::vector<PeerTrial> trials;
  LineReader reader(text);
  std::vector<std::string> tokens;
  while (reader.NextLine(&tokens)) {
    if (tokens.size() != 3) reader.Fail("expected '<trial_id> <setup> <n>'");
    PeerTrial trial;
    trial.id = tokens[0];
    const long setup = reader.Integer(tokens[1]);
    if (setup != 0 && setup != 1) reader.Fail("setup must be 0 (eye-in-hand) or 1 (eye-to-hand)");
    trial.setup = setup == 0 ? core::Setup::kEyeInHand : core::Setup::kEyeToHand;
    const long n = reader.Integer(tokens[2]);
    if (n < 0) reader.Fail("negative station count");
    for (long i = 0; i < n; ++i) {
      if (!reader.NextLine(&tokens)) {
        throw Error(ErrorKind::kBadInput, "trial '" + trial.id + "': expected " +
                                              std::to_string(n) +
                                              " stations, the input ends after " +
                                              std::to_string(i));
      }
      if (tokens.size() != 24) reader.Fail("expected 24 numbers in a station line");
      core::Station s;
      s.utime = static_cast<int64_t>(i);
      s.T_base_ee = reader.Pose(tokens, 0);
      s.T_cam_ref = reader.Pose(tokens, 12);
      trial.stations.push_back(s);
    }
    trials.push_back(std::move(trial));
  }
  return trials;
}

std::string FormatPeerResults(const PeerHarnessOutput& output) {
  std::ostringstream os;
  os << "# cv2 " << output.version << '\n';
  for (const PeerTrialResult& r : output.results) {
    os << r.trial_id << ' ' << ToString(r.method);
    if (r.result.ok) {
      os << " ok";
      WriteRotationTranslation(os, r.result.X);
    } else {
      os << " fail " << OneLine(r.result.message);
    }
    os << '\n';
  }
  return os.str();
}

PeerHarnessOutput ParsePeerResults(const std::string& text) {
  PeerHarnessOutput output;
  LineReader reader(text);
  std::vector<std::string> tokens, comments;
  while (reader.NextLine(&tokens, &comments)) {
    if (tokens.size() < 3) reader.Fail("expected '<trial_id> <method> ok|fail ...'");
    PeerTrialResult r;
    r.trial_id = tokens[0];
    try {
      r.method = ParsePeerMethod(tokens[1]);
    } catch (const std::invalid_argument& e) {
      reader.Fail(e.what());
    }
    if (tokens[2] == "ok") {
      if (tokens.size() != 15) reader.Fail("expected 12 numbers after 'ok'");
      const Eigen::Isometry3d X = reader.Pose(tokens, 3);
      r.result = Accept(X.linear(), X.translation(), "cv2");
    } else if (tokens[2] == "fail") {
      for (size_t k = 3; k < tokens.size(); ++k) {
        r.result.message += (k > 3 ? " " : "") + tokens[k];
      }
    } else {
      reader.Fail("expected 'ok' or 'fail', got '" + tokens[2] + "'");
    }
    output.results.push_back(std::move(r));
  }
  for (const std::string& c : comments) {
    if (c.rfind("cv2 ", 0) == 0) output.version = c.substr(4);
  }
  return output;
}

PeerHarnessRun RunPeerHarness(const PeerHarnessOptions& options,
                              const std::vector<PeerTrial>& trials) {
  PeerHarnessRun run;
  std::error_code error;
  if (!std::filesystem::is_regular_file(options.python, error) ||
      access(options.python.c_str(), X_OK) != 0) {
    run.message = "no Python interpreter at '" + options.python +
                  "' (scripts/bench_env.sh creates it)";
    return run;
  }
  if (!std::filesystem::is_regular_file(options.script, error)) {
    run.message = "no harness script at '" + options.script + "'";
    return run;
  }
  TempDir dir;
  if (dir.path().empty()) {
    run.message = std::string("cannot create a temporary directory: ") + std::strerror(errno);
    return run;
  }
  const std::string input = dir.path() + "/trials.txt";
  const std::string errors = dir.path() + "/stderr.txt";
  {
    std::ofstream out(input);
    out << FormatPeerTrials(trials);
    if (!out.flush()) {
      run.message = "cannot write '" + input + "'";
      return run;
    }
  }
  const std::string command = ShellQuote(options.python) + " " + ShellQuote(options.script) +
                              " " + ShellQuote(input) + " 2>" + ShellQuote(errors);
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) {
    run.message = std::string("popen failed: ") + std::strerror(errno);
    return run;
  }
  std::string text;
  char buf[4096];
  size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), pipe)) > 0) text.append(buf, n);
  const int status = pclose(pipe);
  if (status == -1 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::ostringstream os;
    os << options.python << ' ' << options.script << " failed (";
    if (status != -1 && WIFEXITED(status)) {
      os << "exit " << WEXITSTATUS(status);
    } else {
      os << "status " << status;
    }
    os << "): " << LastLineOf(errors);
    run.message = os.str();
    return run;
  }
  try {
    run.output = ParsePeerResults(text);
  } catch (const Error& e) {
    run.message = std::string("harness output: ") + e.what();
    return run;
  }
  run.ok = true;
  return run;
}

}  // namespace handeye::vision
