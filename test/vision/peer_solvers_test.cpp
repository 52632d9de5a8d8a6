#include "handeye/vision/peer_solvers.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

// What the peers do on degenerate input (Debian 12: OpenCV 4.6.0, ViSP 3.5.0), as the tests
// below pin it down:
//
// - fewer than 3 stations: every OpenCV method throws "At least 3 measurements are needed";
//   ViSP returns -1 on 2 stations and, on 0 or 1, would abort the process from inside GSL,
//   so SolveWithPeer refuses those before calling it.
// - every hand rotation about one axis (planar motion): Park returns NaN, ViSP returns -1 (rank
//   deficient); Tsai and Horaud return a finite rotation that is wrong by degrees without any
//   sign of trouble; Andreff recovers R_X exactly (its translation rows pin the rotation down)
//   and a translation off along the axis; Daniilidis returns the rotation and a translation
//   that can be metres off.
// - pure hand rotation (no translation): Andreff's joint system is singular and OpenCV throws
//   "determinant(R) is null"; the others recover X.
// - pure hand translation: Park and Daniilidis return NaN, ViSP returns -1, Tsai and Horaud
//   return a finite rotation and an absurd translation, Andreff recovers R_X only.
// - a NaN in the input: Daniilidis returns a finite, meaningless X; the others fail (NaN out,
//   Andreff's determinant check, ViSP -1). SolveWithPeer refuses non-finite input for all.
// None of them crashes once SolveWithPeer has screened the input.

namespace handeye::vision {
namespace {

using test::IsometryNear;
using test::RotationError;
using test::TranslationError;

constexpr std::array<PeerMethod, 6> kAllMethods = {
    PeerMethod::kTsai,    PeerMethod::kPark,       PeerMethod::kHoraud,
    PeerMethod::kAndreff, PeerMethod::kDaniilidis, PeerMethod::kVisp};

// Exact-data accuracy. Measured over 200 protocol seeds (10 stations, both setups) the largest
// errors are about 1e-14 rad and 1e-14 m for Tsai, Horaud, Daniilidis and ViSP, 1e-13 rad for
// Andreff (a 12-column SVD least squares) and 1e-13 m for Park, whose (M^T M)^(-1/2) M^T
// squares the conditioning. The bounds leave three orders of magnitude for other LAPACK
// builds; OpenCV's own regression test uses 1e-8 for all five.
struct ExactTolerance {
  PeerMethod method;
  double rot_rad;
  double trans_m;
};
constexpr std::array<ExactTolerance, 6> kExactTolerances = {{
    {PeerMethod::kTsai, 1e-11, 1e-11},
    {PeerMethod::kPark, 1e-11, 1e-10},
    {PeerMethod::kHoraud, 1e-11, 1e-11},
    {PeerMethod::kAndreff, 1e-10, 1e-11},
    {PeerMethod::kDaniilidis, 1e-11, 1e-11},
    {PeerMethod::kVisp, 1e-11, 1e-11},
}};

ExactTolerance ToleranceOf(PeerMethod method) {
  for (const ExactTolerance& t : kExactTolerances) {
    if (t.method == method) return t;
  }
  FAIL("no tolerance for " << ToString(method));
  return {};
}

// With the protocol's noise (2 mrad / 5 mm on the camera, 1 mrad / 1 mm on the robot, 10
// stations) the worst of 200 seeds is 0.011 rad and 0.06 m for every method; these are the
// bounds of OpenCV's own regression test (rvec 2e-2, tvec 5e-2), with translation widened to
// 0.1 m because our protocol draws unit rotation axes, not OpenCV's shorter ones.
constexpr double kNoisyRotTolRad = 2e-2;
constexpr double kNoisyTransTolM = 0.1;

core::SyntheticDataset Protocol(core::Setup setup, uint64_t seed, double noise_scale,
                                int stations = 10) {
  core::ProtocolOptions o;
  o.setup = setup;
  o.noise_scale = noise_scale;
  o.stations = stations;
  return core::MakeProtocolDataset(o, seed);
}

// The protocol with hand rotations up to 170 degrees instead of 45, so that many relative
// motions turn by more than 120 degrees: where a rotation's quaternion can come out with a
// negative real part, which OpenCV before its 2024 fix (PR 24897) did not normalise.
core::SyntheticDataset WideProtocol(uint64_t seed) {
  core::ProtocolOptions o;
  o.noise_scale = 0.0;
  o.gripper_max_angle_rad = 170.0 * M_PI / 180.0;
  return core::MakeProtocolDataset(o, seed);
}

// Methods whose result on WideProtocol is exact in every OpenCV version; Debian's 4.6 gets
// Tsai (median 3 degrees off over 200 seeds) and Daniilidis (2 degrees, metres in
// translation, sometimes NaN) wrong on such exact data, which the PyPI release fixes.
constexpr std::array<PeerMethod, 4> kSignSafeMethods = {PeerMethod::kPark, PeerMethod::kHoraud,
                                                        PeerMethod::kAndreff, PeerMethod::kVisp};

// A failure is fine on degenerate data, as long as it says why and is one line.
void CheckOneLineMessage(const PeerResult& r) {
  CHECK_FALSE(r.message.empty());
  CHECK(r.message.find('\n') == std::string::npos);
}

TEST_CASE("Peer method names round-trip", "[peer]") {
  for (const PeerMethod m : kAllMethods) CHECK(ParsePeerMethod(ToString(m)) == m);
  CHECK(std::string(ToString(PeerMethod::kDaniilidis)) == "daniilidis");
  CHECK(std::string(ToString(PeerMethod::kVisp)) == "visp");
}

TEST_CASE("An unknown peer method name is rejected with the accepted names", "[peer]") {
  CHECK_THROWS_WITH(ParsePeerMethod("Tsai"),
                    Catch::Contains("'Tsai'") && Catch::Contains("tsai, park, horaud"));
  CHECK_THROWS_AS(ParsePeerMethod(""), std::invalid_argument);
}

TEST_CASE("Every peer recovers X from exact protocol data", "[peer]") {
  const int seed = GENERATE(range(0, 20));
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  const core::SyntheticDataset data = Protocol(setup, static_cast<uint64_t>(seed), 0.0);
  for (const PeerMethod m : kAllMethods) {
    INFO("method " << ToString(m) << ", seed " << seed << ", eye-to-hand "
                   << (setup == core::Setup::kEyeToHand));
    const PeerResult r = SolveWithPeer(m, setup, data.stations);
    REQUIRE(r.ok);
    CHECK(r.message.empty());
    const ExactTolerance tol = ToleranceOf(m);
    CHECK_THAT(r.X, IsometryNear(data.X, tol.rot_rad, tol.trans_m));
  }
}

TEST_CASE("Three stations are enough for every peer on exact data", "[peer]") {
  const core::SyntheticDataset data = Protocol(core::Setup::kEyeInHand, 7, 0.0, 3);
  for (const PeerMethod m : kAllMethods) {
    INFO("method " << ToString(m));
    const PeerResult r = SolveWithPeer(m, data.setup, data.stations);
    REQUIRE(r.ok);
    // Two independent motions leave less redundancy: Park's translation loses most.
    CHECK_THAT(r.X, IsometryNear(data.X, 1e-10, 1e-9));
  }
}

TEST_CASE("Rotations beyond 120 degrees: the sign-safe peers stay exact", "[peer]") {
  const int seed = GENERATE(range(0, 10));
  const core::SyntheticDataset data = WideProtocol(static_cast<uint64_t>(seed));
  for (const PeerMethod m : kAllMethods) {
    INFO("method " << ToString(m) << ", seed " << seed);
    const PeerResult r = SolveWithPeer(m, data.setup, data.stations);
    const bool sign_safe = std::find(kSignSafeMethods.begin(), kSignSafeMethods.end(), m) !=
                           kSignSafeMethods.end();
    if (sign_safe) {
      REQUIRE(r.ok);
      const ExactTolerance tol = ToleranceOf(m);
      CHECK_THAT(r.X, IsometryNear(data.X, tol.rot_rad, tol.trans_m));
    } else if (r.ok) {
      // Debian's Tsai and Daniilidis: a valid transform, not necessarily the right one.
      CHECK(core::IsValidRigid(r.X));
    } else {
      CheckOneLineMessage(r);
    }
  }
}

TEST_CASE("Every peer stays within the OpenCV protocol bounds on noisy data", "[peer]") {
  const int seed = GENERATE(range(0, 20));
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  const core::SyntheticDataset data = Protocol(setup, static_cast<uint64_t>(seed), 1.0);
  for (const PeerMethod m : kAllMethods) {
    INFO("method " << ToString(m) << ", seed " << seed);
    const PeerResult r = SolveWithPeer(m, setup, data.stations);
    REQUIRE(r.ok);
    CHECK_THAT(r.X, IsometryNear(data.X, kNoisyRotTolRad, kNoisyTransTolM));
  }
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST_CASE("Peer errors shrink with more stations", "[peer]") {
  constexpr int kSeeds = 15;
  for (const PeerMethod m : kAllMethods) {
    INFO("method " << ToString(m));
    std::vector<double> rot_few, rot_many, trans_few, trans_many;
    for (int seed = 0; seed < kSeeds; ++seed) {
      const auto few = Protocol(core::Setup::kEyeInHand, static_cast<uint64_t>(seed), 1.0, 5);
      const auto many = Protocol(core::Setup::kEyeInHand, static_cast<uint64_t>(seed), 1.0, 20);
      const PeerResult a = SolveWithPeer(m, few.setup, few.stations);
      const PeerResult b = SolveWithPeer(m, many.setup, many.stations);
      REQUIRE(a.ok);
      REQUIRE(b.ok);
      rot_few.push_back(RotationError(a.X, few.X));
      trans_few.push_back(TranslationError(a.X, few.X));
      rot_many.push_back(RotationError(b.X, many.X));
      trans_many.push_back(TranslationError(b.X, many.X));
    }
    CHECK(Median(rot_many) < Median(rot_few));
    CHECK(Median(trans_many) < Median(trans_few));
  }
}

TEST_CASE("Fewer than three stations: OpenCV refuses, ViSP fails or is screened", "[peer]") {
  const core::SyntheticDataset data = Protocol(core::Setup::kEyeInHand, 1, 0.0);
  const size_t n = GENERATE(0u, 1u, 2u);
  const std::vector<core::Station> stations(data.stations.begin(), data.stations.begin() + n);
  for (const PeerMethod m : kOpenCvMethods) {
    INFO("method " << ToString(m) << ", " << n << " stations");
    const PeerResult r = SolveWithPeer(m, data.setup, stations);
    CHECK_FALSE(r.ok);
    CHECK_THAT(r.message, Catch::Contains("At least 3 measurements are needed"));
    CheckOneLineMessage(r);
  }
  INFO(n << " stations");
  const PeerResult visp = SolveWithPeer(PeerMethod::kVisp, data.setup, stations);
  CHECK_FALSE(visp.ok);
  CheckOneLineMessage(visp);
  if (n < 2) {
    CHECK_THAT(visp.message, Catch::Contains("ViSP: needs at least 2 stations"));
  } else {
    // The message is ViSP's own diagnostics, captured from its standard output.
    CHECK_THAT(visp.message, Catch::Contains("calibrate returned -1") &&
                                 Catch::Contains("Problem in solving Hand-Eye Rotation"));
  }
}

// The behaviour on degenerate motions, per method: ok = false with a message, or a finite
// rigid result (possibly wrong: the degenerate cases are exactly where these libraries give
// no warning). Table filled from the file comment above.
enum class Expect { kFail, kWrongRotation, kRotationOnly, kFull, kAnything };

struct DegenerateCase {
  const char* name;
  core::SyntheticDataset data;
  std::array<Expect, 6> expect;  // in kAllMethods order
};

std::vector<DegenerateCase> DegenerateCases(uint64_t seed) {
  using E = Expect;
  core::FamilyOptions axis;
  axis.family = core::MotionFamily::kSingleAxis;
  core::FamilyOptions translation;
  translation.family = core::MotionFamily::kPureTranslation;
  core::FamilyOptions rotation;
  rotation.family = core::MotionFamily::kPureRotation;
  core::SyntheticDataset same = Protocol(core::Setup::kEyeInHand, seed, 0.0);
  for (core::Station& s : same.stations) s = same.stations.front();
  // Expectations in kAllMethods order: tsai, park, horaud, andreff, daniilidis, visp.
  return {
      {"single axis", core::MakeFamilyDataset(axis, seed),
       {E::kWrongRotation, E::kFail, E::kWrongRotation, E::kRotationOnly, E::kAnything, E::kFail}},
      {"pure translation", core::MakeFamilyDataset(translation, seed),
       {E::kAnything, E::kFail, E::kAnything, E::kRotationOnly, E::kFail, E::kFail}},
      {"pure rotation", core::MakeFamilyDataset(rotation, seed),
       {E::kFull, E::kFull, E::kFull, E::kFail, E::kFull, E::kFull}},
      {"identical stations", same,
       {E::kAnything, E::kFail, E::kAnything, E::kFail, E::kFail, E::kFail}},
  };
}

TEST_CASE("Degenerate motions give a failure or a result, never a crash", "[peer]") {
  // A wrong rotation is wrong by degrees, far above exact-data rounding.
  constexpr double kWrongRad = 0.01;
  constexpr double kExactRad = 1e-9;
  constexpr double kExactM = 1e-9;
  const int seed = GENERATE(range(0, 5));
  for (const DegenerateCase& c : DegenerateCases(static_cast<uint64_t>(seed))) {
    for (size_t k = 0; k < kAllMethods.size(); ++k) {
      const PeerMethod m = kAllMethods[k];
      INFO(c.name << ", method " << ToString(m) << ", seed " << seed);
      const PeerResult r = SolveWithPeer(m, c.data.setup, c.data.stations);
      if (!r.ok) {
        CheckOneLineMessage(r);
      } else {
        CHECK(core::IsValidRigid(r.X));
      }
      switch (c.expect[k]) {
        case Expect::kFail: CHECK_FALSE(r.ok); break;
        case Expect::kWrongRotation:
          CHECK(r.ok);
          CHECK(RotationError(r.X, c.data.X) > kWrongRad);
          break;
        case Expect::kRotationOnly:
          CHECK(r.ok);
          CHECK(RotationError(r.X, c.data.X) < kExactRad);
          break;
        case Expect::kFull:
          CHECK(r.ok);
          CHECK_THAT(r.X, IsometryNear(c.data.X, kExactRad, kExactM));
          break;
        case Expect::kAnything: break;
      }
    }
  }
}

core::Station MakeStation(uint64_t* state) {
  core::Station s;
  s.T_base_ee = core::RandomProtocolPose(state, 0.1, 3.0, 0.1, 2.0);
  s.T_cam_ref = core::RandomProtocolPose(state, 0.1, 3.0, 0.1, 2.0);
  return s;
}

TEST_CASE("Peer trials round-trip through their text format bit for bit", "[peer][harness]") {
  uint64_t state = 11;
  std::vector<PeerTrial> trials(3);
  trials[0] = {"a", core::Setup::kEyeInHand, {}};
  trials[1] = {"trial-2", core::Setup::kEyeToHand, {}};
  trials[2] = {"empty", core::Setup::kEyeInHand, {}};
  for (int i = 0; i < 4; ++i) trials[0].stations.push_back(MakeStation(&state));
  for (int i = 0; i < 3; ++i) trials[1].stations.push_back(MakeStation(&state));
  trials[1].stations[0].T_cam_ref.translation() << 1e-300, -0.1, 12345.678901234567;

  const std::vector<PeerTrial> back = ParsePeerTrials(FormatPeerTrials(trials));
  REQUIRE(back.size() == trials.size());
  for (size_t t = 0; t < trials.size(); ++t) {
    CHECK(back[t].id == trials[t].id);
    CHECK(back[t].setup == trials[t].setup);
    REQUIRE(back[t].stations.size() == trials[t].stations.size());
    for (size_t i = 0; i < trials[t].stations.size(); ++i) {
      CHECK(back[t].stations[i].T_base_ee.matrix() == trials[t].stations[i].T_base_ee.matrix());
      CHECK(back[t].stations[i].T_cam_ref.matrix() == trials[t].stations[i].T_cam_ref.matrix());
    }
  }
}

TEST_CASE("Peer results round-trip through their text format", "[peer][harness]") {
  uint64_t state = 5;
  PeerHarnessOutput output;
  output.version = "5.1.0";
  PeerTrialResult ok;
  ok.trial_id = "7";
  ok.method = PeerMethod::kHoraud;
  ok.result.ok = true;
  ok.result.X = core::RandomProtocolPose(&state, 0.1, 3.0, 0.1, 2.0);
  PeerTrialResult fail;
  fail.trial_id = "8";
  fail.method = PeerMethod::kDaniilidis;
  fail.result.message = "cv2 returned a non-finite result";
  output.results = {ok, fail};

  const PeerHarnessOutput back = ParsePeerResults(FormatPeerResults(output));
  CHECK(back.version == "5.1.0");
  REQUIRE(back.results.size() == 2);
  CHECK(back.results[0].trial_id == "7");
  CHECK(back.results[0].method == PeerMethod::kHoraud);
  CHECK(back.results[0].result.ok);
  CHECK(back.results[0].result.X.matrix() == ok.result.X.matrix());
  CHECK(back.results[1].trial_id == "8");
  CHECK(back.results[1].method == PeerMethod::kDaniilidis);
  CHECK_FALSE(back.results[1].result.ok);
  CHECK(back.results[1].result.message == fail.result.message);
}

TEST_CASE("Harness results are screened like library results", "[peer][harness]") {
  const std::string identity = "0 tsai ok 1 0 0 0 1 0 0 0 1 0.1 0.2 0.3\n";
  const auto good = ParsePeerResults("# cv2 9.9\n" + identity);
  REQUIRE(good.results.size() == 1);
  CHECK(good.results[0].result.ok);
  CHECK(good.results[0].result.X.translation() == Eigen::Vector3d(0.1, 0.2, 0.3));
  const auto skewed = ParsePeerResults("0 park ok 2 0 0 0 1 0 0 0 1 0 0 0\n");
  CHECK_FALSE(skewed.results[0].result.ok);
  CHECK_THAT(skewed.results[0].result.message, Catch::Contains("non-orthonormal"));
  const auto nan = ParsePeerResults("0 park ok nan 0 0 0 1 0 0 0 1 0 0 0\n");
  CHECK_FALSE(nan.results[0].result.ok);
  CHECK_THAT(nan.results[0].result.message, Catch::Contains("non-finite"));
}

TEST_CASE("Malformed harness text is rejected with its line number", "[peer][harness]") {
  CHECK_THROWS_WITH(ParsePeerResults("# cv2 5\n\n0 tsai maybe 1 2\n"),
                    Catch::Contains("line 3") && Catch::Contains("'ok' or 'fail'"));
  CHECK_THROWS_WITH(ParsePeerResults("0 tsai ok 1 0 0\n"),
                    Catch::Contains("line 1") && Catch::Contains("12 numbers"));
  CHECK_THROWS_WITH(ParsePeerResults("0 newton fail x\n"), Catch::Contains("'newton'"));
  CHECK_THROWS_WITH(ParsePeerTrials("t 0 1\n1 2 3\n"),
                    Catch::Contains("line 2") && Catch::Contains("24 numbers"));
  CHECK_THROWS_WITH(ParsePeerTrials("t 2 0\n"), Catch::Contains("setup must be 0"));
  CHECK_THROWS_WITH(ParsePeerTrials("t 0 2\n" + std::string(47, ' ') + "\n"),
                    Catch::Contains("expected 2 stations"));
  CHECK_THROWS_WITH(ParsePeerTrials("t 0 x\n"), Catch::Contains("not an integer 'x'"));
  CHECK_THROWS_MATCHES(ParsePeerResults("0 tsai ok 1 0 0\n"), Error,
                       test::HasErrorKind(ErrorKind::kBadInput));
  CHECK_THROWS_MATCHES(ParsePeerTrials("t 0 2\n"), Error,
                       test::HasErrorKind(ErrorKind::kBadInput));
  CHECK_THROWS_AS(FormatPeerTrials({{"has blank", core::Setup::kEyeInHand, {}}}),
                  std::invalid_argument);
  CHECK_THROWS_AS(FormatPeerTrials({{"", core::Setup::kEyeInHand, {}}}), std::invalid_argument);
}

TEST_CASE("A station with a non-finite pose is refused for every peer", "[peer]") {
  const bool in_camera = GENERATE(false, true);
  core::SyntheticDataset data = Protocol(core::Setup::kEyeInHand, 3, 0.0);
  if (in_camera) {
    data.stations[2].T_cam_ref.translation().x() = std::nan("");
  } else {
    data.stations[2].T_base_ee.linear()(1, 1) = std::numeric_limits<double>::infinity();
  }
  for (const PeerMethod m : kAllMethods) {
    INFO("method " << ToString(m));
    const PeerResult r = SolveWithPeer(m, data.setup, data.stations);
    CHECK_FALSE(r.ok);
    CHECK(r.message == "station 2 has a non-finite pose");
  }
}

// A scratch directory under the system temp dir, removed at the end of the test.
class ScratchDir {
 public:
  ScratchDir() {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "handeye-peer-test-XXXXXX").string();
    REQUIRE(mkdtemp(pattern.data()) != nullptr);
    path_ = pattern;
  }
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  std::string Write(const std::string& name, const std::string& text) const {
    const std::string p = path_ + "/" + name;
    std::ofstream(p) << text;
    return p;
  }

 private:
  std::string path_;
};

TEST_CASE("A missing interpreter or harness is an error value", "[peer][harness]") {
  const std::vector<PeerTrial> trials = {
      {"0", core::Setup::kEyeInHand, Protocol(core::Setup::kEyeInHand, 0, 0.0).stations}};
  const PeerHarnessRun no_python = RunPeerHarness({"/nonexistent/bin/python", "x.py"}, trials);
  CHECK_FALSE(no_python.ok);
  CHECK_THAT(no_python.message, Catch::Contains("no Python interpreter at '/nonexistent"));
  const PeerHarnessRun no_script = RunPeerHarness({"/bin/sh", "/nonexistent/peer.py"}, trials);
  CHECK_FALSE(no_script.ok);
  CHECK_THAT(no_script.message, Catch::Contains("no harness script"));
}

TEST_CASE("A failing or garbling harness is an error value with its reason", "[peer][harness]") {
  // /bin/sh stands in for a Python without cv2: it gets the script and the input path.
  ScratchDir dir;
  const std::vector<PeerTrial> trials = {
      {"0", core::Setup::kEyeInHand, Protocol(core::Setup::kEyeInHand, 0, 0.0).stations}};
  const std::string no_cv2 = dir.Write(
      "no_cv2.sh",
      "echo 'Traceback (most recent call last):' >&2\n"
      "echo \"ModuleNotFoundError: No module named 'cv2'\" >&2\nexit 1\n");
  const PeerHarnessRun failed = RunPeerHarness({"/bin/sh", no_cv2}, trials);
  CHECK_FALSE(failed.ok);
  CHECK_THAT(failed.message,
             Catch::Contains("exit 1") && Catch::Contains("No module named 'cv2'"));

  const std::string garbage = dir.Write("garbage.sh", "echo '# cv2 0'\necho 'hello world'\n");
  const PeerHarnessRun garbled = RunPeerHarness({"/bin/sh", garbage}, trials);
  CHECK_FALSE(garbled.ok);
  CHECK_THAT(garbled.message, Catch::Contains("harness output: line 2"));

  // The input file reaches the script as its argument, in the documented format.
  const std::string echo = dir.Write("echo.sh", "grep -c . \"$1\" | sed 's/^/# lines /'\n");
  const PeerHarnessRun echoed = RunPeerHarness({"/bin/sh", echo}, trials);
  CHECK(echoed.ok);
  CHECK(echoed.output.results.empty());
}

// The venv that scripts/bench_env.sh creates; empty when there is none. Never created here:
// ctest downloads nothing.
std::string BenchPython() {
  const char* env = std::getenv("HANDEYE_BENCH_VENV");
  const std::string venv =
      env != nullptr && *env != '\0' ? env : std::string(HANDEYE_SOURCE_DIR) + "/build/bench-venv";
  const std::string python = venv + "/bin/python";
  return access(python.c_str(), X_OK) == 0 ? python : "";
}

TEST_CASE("The PyPI OpenCV harness recovers X from exact data", "[peer][harness][pypi]") {
  const std::string python = BenchPython();
  if (python.empty()) {
    WARN("skipped: no bench venv (run scripts/bench_env.sh, or set HANDEYE_BENCH_VENV)");
    return;
  }
  std::vector<PeerTrial> trials;
  std::vector<core::SyntheticDataset> data;
  for (int seed = 0; seed < 4; ++seed) {
    const core::Setup setup = seed % 2 == 0 ? core::Setup::kEyeInHand : core::Setup::kEyeToHand;
    data.push_back(Protocol(setup, static_cast<uint64_t>(seed), 0.0));
    trials.push_back({"seed" + std::to_string(seed), setup, data.back().stations});
  }
  // The data Debian's Tsai and Daniilidis get wrong: the current release is exact on it.
  for (int seed = 0; seed < 4; ++seed) {
    data.push_back(WideProtocol(static_cast<uint64_t>(seed)));
    trials.push_back({"wide" + std::to_string(seed), data.back().setup, data.back().stations});
  }
  const PeerHarnessRun run =
      RunPeerHarness({python, std::string(HANDEYE_SOURCE_DIR) + "/scripts/peer_opencv.py"}, trials);
  INFO(run.message);
  REQUIRE(run.ok);
  CHECK_FALSE(run.output.version.empty());
  REQUIRE(run.output.results.size() == trials.size() * kOpenCvMethods.size());
  for (size_t k = 0; k < run.output.results.size(); ++k) {
    const PeerTrialResult& r = run.output.results[k];
    const size_t t = k / kOpenCvMethods.size();
    INFO("cv2 " << run.output.version << ", trial " << r.trial_id << ", method "
                << ToString(r.method) << ": " << r.result.message);
    CHECK(r.trial_id == trials[t].id);
    CHECK(r.method == kOpenCvMethods[k % kOpenCvMethods.size()]);
    REQUIRE(r.result.ok);
    const ExactTolerance tol = ToleranceOf(r.method);
    CHECK_THAT(r.result.X, IsometryNear(data[t].X, tol.rot_rad, tol.trans_m));
  }
}

}  // namespace
}  // namespace handeye::vision
