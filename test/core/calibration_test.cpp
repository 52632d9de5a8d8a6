#include "handeye/core/calibration.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <vector>

#include <catch2/catch.hpp>
#include <Eigen/Cholesky>

#include "handeye/core/lie.h"
#include "handeye/core/station_screening.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"
#include "support/nees.h"
#include "support/shared_errors.h"

namespace handeye::core {
namespace {

using test::IsometryNear;
using test::RotationError;
using test::TranslationError;

constexpr double kDeg = M_PI / 180.0;
// Exact data: every step is a linear solve or a converged LM on exact residuals.
constexpr double kExactTol = 1e-8;

SyntheticDataset Protocol(uint64_t seed, int stations = 15) {
  ProtocolOptions po;
  po.stations = stations;
  return MakeProtocolDataset(po, seed);
}

// The data set without the stations in `drop`.
std::vector<Station> Without(const std::vector<Station>& stations, const std::vector<int>& drop) {
  std::vector<Station> out;
  for (size_t i = 0; i < stations.size(); ++i) {
    if (std::find(drop.begin(), drop.end(), static_cast<int>(i)) == drop.end()) out.push_back(stations[i]);
  }
  return out;
}

std::vector<int> RejectedIndices(const Calibration& c) {
  std::vector<int> out;
  for (const RejectedStation& r : c.rejected) out.push_back(r.index);
  return out;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Normalised estimation error squared of X against the truth under the reported covariance:
// X_true = X Exp(d) with the refinement's right perturbation (R Exp(w), t + R v).
TEST_CASE("chi-square quantiles match tabulated values", "[calibration]") {
  // Tabulated: chi2(6) 0.99 = 16.8119, 0.999 = 22.4577; chi2(2) 0.95 = 5.9915;
  // chi2(3) 0.99 = 11.3449 (Wilson-Hilferty within 1 %).
  CHECK(ChiSquareQuantile(0.99, 6) == Approx(16.8119).epsilon(1e-5));
  CHECK(ChiSquareQuantile(0.999, 6) == Approx(22.4577).epsilon(1e-5));
  CHECK(ChiSquareQuantile(0.95, 2) == Approx(5.9915).epsilon(1e-4));
  CHECK(ChiSquareQuantile(0.99, 3) == Approx(11.3449).epsilon(1e-2));
  CHECK_THROWS_AS(ChiSquareQuantile(1.0, 6), std::invalid_argument);
}

TEST_CASE("studentized station quantiles are 6 F(6, dof) and tend to chi-square(6)",
          "[calibration]") {
  // Tabulated F quantiles: F(6, 12) 0.99 = 4.821, F(6, 30) 0.95 = 2.421, F(6, 60) 0.99 = 3.119.
  CHECK(StudentizedStationQuantile(0.99, 12) == Approx(6 * 4.821).epsilon(1e-3));
  CHECK(StudentizedStationQuantile(0.95, 30) == Approx(6 * 2.421).epsilon(1e-3));
  CHECK(StudentizedStationQuantile(0.99, 60) == Approx(6 * 3.119).epsilon(1e-3));
  CHECK(StudentizedStationQuantile(0.999, 1e7) == Approx(ChiSquareQuantile(0.999, 6)).epsilon(1e-4));
  CHECK(StudentizedStationQuantile(0.999, 24) > ChiSquareQuantile(0.999, 6));
  CHECK_THROWS_AS(StudentizedStationQuantile(0.99, 0.0), std::invalid_argument);
}

TEST_CASE("exact data calibrates to the truth with no station rejected", "[calibration]") {
  const uint64_t seed = GENERATE(range(1, 6));
  SyntheticDataset data = Protocol(seed);
  data.stations = data.truth;
  for (CalibrationMethod m :
       {CalibrationMethod::kRefined, CalibrationMethod::kJoint, CalibrationMethod::kTwoStep}) {
    CalibrationOptions options;
    options.method = m;
    const Calibration c = CalibrateStations(data.stations, data.setup, options);
    INFO(ToString(m) << ": " << c.solution.message);
    CHECK(c.solution.status == HandEyeSolution::Status::kFull);
    CHECK(c.rejected.empty());
    CHECK_THAT(c.solution.X, IsometryNear(data.X, kExactTol, kExactTol));
  }
}

enum class Corruption { kRobotShift, kCameraTurn };

// Corrupts station i: its robot x translation shifted by `amount` (metres), or its camera
// rotation turned by `amount` (rad) about the camera's optical axis.
void Corrupt(Station* s, Corruption kind, double amount) {
  if (kind == Corruption::kRobotShift) {
    s->T_base_ee.translation().x() += amount;
  } else {
    s->T_cam_ref.linear() = ExpSO3(Eigen::Vector3d(0.0, 0.0, amount)) * s->T_cam_ref.linear();
  }
}

// Errors of the calibration of corrupted data and of the same data without the corrupted
// stations, over seeds.
struct ErrorsAgainstClean {
  std::vector<double> rot, rot_clean, trans, trans_clean;

  // Calibrates both and records their errors; returns the calibration of the corrupted data.
  Calibration Add(const SyntheticDataset& data, const std::vector<int>& bad) {
    const Calibration c = CalibrateStations(data.stations, data.setup, CalibrationOptions{});
    const Calibration clean =
        CalibrateStations(Without(data.stations, bad), data.setup, CalibrationOptions{});
    rot.push_back(RotationError(c.solution.X, data.X));
    rot_clean.push_back(RotationError(clean.solution.X, data.X));
    trans.push_back(TranslationError(c.solution.X, data.X));
    trans_clean.push_back(TranslationError(clean.solution.X, data.X));
    return c;
  }
  double RotationRatio() const { return Median(rot) / Median(rot_clean); }
  double TranslationRatio() const { return Median(trans) / Median(trans_clean); }
};

TEST_CASE("one grossly wrong station is named, left out, and does not move the result",
          "[calibration]") {
  const auto [kind, amount] = GENERATE(table<Corruption, double>({
      {Corruption::kRobotShift, 0.3},
      {Corruption::kRobotShift, 2.0},
      {Corruption::kRobotShift, 1e6},
      {Corruption::kCameraTurn, 30.0 * kDeg},
  }));
  int exact_rejections = 0;
  constexpr int kSeeds = 20;
  ErrorsAgainstClean errors;
  for (uint64_t seed = 1; seed <= kSeeds; ++seed) {
    SyntheticDataset data = Protocol(seed);
    const int bad = static_cast<int>(seed % 15);
    Corrupt(&data.stations[static_cast<size_t>(bad)], kind, amount);
    const Calibration c = errors.Add(data, {bad});
    INFO("seed " << seed << ": " << c.solution.message);
    REQUIRE(c.solution.status == HandEyeSolution::Status::kFull);
    const std::vector<int> rejected = RejectedIndices(c);
    CHECK(std::find(rejected.begin(), rejected.end(), bad) != rejected.end());
    if (rejected == std::vector<int>{bad}) ++exact_rejections;
  }
  // Good stations are rejected at the test's false-alarm rate (1 % per set), so nearly
  // every set loses exactly the corrupted station, and the result is the clean one.
  CHECK(exact_rejections >= kSeeds - 2);
  CHECK(errors.RotationRatio() <= 1.1);
  CHECK(errors.TranslationRatio() <= 1.1);
}

TEST_CASE("three gross outliers among 15 stations are all left out", "[calibration]") {
  ErrorsAgainstClean errors;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    SyntheticDataset data = Protocol(seed);
    const std::vector<int> bad = {1, 7, 12};
    Corrupt(&data.stations[1], Corruption::kRobotShift, 0.5);
    Corrupt(&data.stations[7], Corruption::kCameraTurn, 30.0 * kDeg);
    Corrupt(&data.stations[12], Corruption::kRobotShift, -1e3);
    const Calibration c = errors.Add(data, bad);
    INFO("seed " << seed << ": " << c.solution.message);
    REQUIRE(c.solution.status == HandEyeSolution::Status::kFull);
    const std::vector<int> rejected = RejectedIndices(c);
    for (int b : bad) CHECK(std::find(rejected.begin(), rejected.end(), b) != rejected.end());
  }
  CHECK(errors.RotationRatio() <= 1.25);
  CHECK(errors.TranslationRatio() <= 1.25);
}

TEST_CASE("a mildly wrong station moves the result little", "[calibration]") {
  ErrorsAgainstClean errors;
  for (uint64_t seed = 1; seed <= 40; ++seed) {
    SyntheticDataset data = Protocol(seed);
    const int bad = static_cast<int>(seed % 15);
    Corrupt(&data.stations[static_cast<size_t>(bad)], Corruption::kRobotShift, 0.05);
    errors.Add(data, {bad});
  }
  INFO("median error ratios: rotation " << errors.RotationRatio() << ", translation "
                                        << errors.TranslationRatio());
  CHECK(errors.RotationRatio() <= 1.35);
  CHECK(errors.TranslationRatio() <= 1.35);
}

TEST_CASE("the same data in millimetres give the same rotation and 1000x the translation",
          "[calibration][units]") {
  const uint64_t seed = GENERATE(range(1, 6));
  const SyntheticDataset data = Protocol(seed);
  std::vector<Station> mm = data.stations;
  for (Station& s : mm) {
    s.T_base_ee.translation() *= 1000.0;
    s.T_cam_ref.translation() *= 1000.0;
  }
  for (CalibrationMethod m :
       {CalibrationMethod::kRefined, CalibrationMethod::kJoint, CalibrationMethod::kTwoStep}) {
    CalibrationOptions options;
    options.method = m;
    const Calibration a = CalibrateStations(data.stations, data.setup, options);
    const Calibration b = CalibrateStations(mm, data.setup, options);
    INFO(ToString(m) << ": " << a.solution.message << " / " << b.solution.message);
    REQUIRE(a.solution.status == b.solution.status);
    CHECK(RotationError(a.solution.X, b.solution.X) <= 1e-3 * kDeg);
    const Eigen::Vector3d t_a = a.solution.X.translation();
    const Eigen::Vector3d t_b = b.solution.X.translation() / 1000.0;
    CHECK((t_a - t_b).norm() <= 1e-4 * t_a.norm());
    CHECK(RejectedIndices(a) == RejectedIndices(b));
  }
}

// The protocol's rotation and translation noise (robot and camera) scaled by these factors,
// and the protocol with `stations` stations at such a noise.
Catch::Generators::GeneratorWrapper<std::tuple<double, double>> NoiseFactors() {
  return Catch::Generators::table<double, double>({
      {1.0, 1.0},
      {0.1, 1.0},
      {1.0, 0.1},
      {0.25, 0.25},
      {4.0, 4.0},
  });
}

ProtocolOptions ScaledNoise(int stations, double rot_factor, double trans_factor) {
  ProtocolOptions po;
  po.stations = stations;
  po.robot_rot_noise_rad *= rot_factor;
  po.camera_rot_noise_rad *= rot_factor;
  po.robot_trans_noise_m *= trans_factor;
  po.camera_trans_noise_m *= trans_factor;
  return po;
}

// The covariance is calibrated: over seeded trials the mean NEES is close to 6, and the
// truth lies within the chi-square(6) 99 % ellipsoid in at least 95 % of the runs.
TEST_CASE("the published covariance is calibrated at any noise level and ratio",
          "[calibration][covariance]") {
  const auto [rot_factor, trans_factor] = GENERATE(NoiseFactors());
  constexpr int kTrials = 150;
  const double inside_bound = ChiSquareQuantile(0.99, 6);
  double nees_sum = 0.0;
  int inside = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const SyntheticDataset data =
        MakeProtocolDataset(ScaledNoise(15, rot_factor, trans_factor), 1000 + static_cast<uint64_t>(trial));
    const Calibration c = CalibrateStations(data.stations, data.setup, CalibrationOptions{});
    REQUIRE(c.solution.status == HandEyeSolution::Status::kFull);
    const double nees = test::Nees(c.solution.X, data.X, c.solution.covariance);
    nees_sum += nees;
    if (nees <= inside_bound) ++inside;
  }
  const double mean_nees = nees_sum / kTrials;
  INFO("rotation noise x" << rot_factor << ", translation noise x" << trans_factor
                          << ": mean NEES " << mean_nees << ", inside " << inside << " / " << kTrials);
  CHECK(mean_nees >= 4.5);
  CHECK(mean_nees <= 8.0);
  CHECK(inside >= 0.95 * kTrials);
}

// The linear estimate the daemon publishes between refinements (CalibrateLinear over all
// pairs of stations it has tested) claims no more than it knows: its covariance, inflated for
// the reuse of each station in every pair, holds the truth as often as a covariance should.
// Measured (2026-12-17): mean NEES 5.7 to 7.0 and 143 to 148 of 150 inside over the table
// (32 to 190 and as few as 0 of 150 before the inflation).
TEST_CASE("the linear estimate's covariance holds the truth at any noise level and ratio",
          "[calibration][covariance]") {
  const auto [rot_factor, trans_factor] = GENERATE(NoiseFactors());
  const int stations = GENERATE(8, 15, 60);
  constexpr int kTrials = 150;
  const double inside_bound = ChiSquareQuantile(0.99, 6);
  double nees_sum = 0.0;
  int inside = 0, full = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const SyntheticDataset data =
        MakeProtocolDataset(ScaledNoise(stations, rot_factor, trans_factor), 2000 + static_cast<uint64_t>(trial));
    const Calibration c = CalibrateLinear(data.stations, data.setup, CalibrationOptions{});
    if (c.solution.status != HandEyeSolution::Status::kFull) continue;
    ++full;
    const double nees = test::Nees(c.solution.X, data.X, c.solution.covariance);
    nees_sum += nees;
    if (nees <= inside_bound) ++inside;
  }
  const double mean_nees = nees_sum / std::max(full, 1);
  INFO(stations << " stations, rotation noise x" << rot_factor << ", translation noise x" << trans_factor
                << ": full " << full << ", mean NEES " << mean_nees << ", inside " << inside);
  CHECK(full >= 0.8 * kTrials);
  CHECK(mean_nees >= 4.5);
  CHECK(mean_nees <= 8.0);
  CHECK(inside >= 0.95 * full);
}

TEST_CASE("a robot that never moves is insufficient, not pure translation", "[calibration]") {
  // Every station at the same pose, measured with the protocol's noise.
  ProtocolOptions po;
  po.stations = 15;
  const SyntheticDataset base = MakeProtocolDataset(po, 7);
  std::vector<Station> still;
  uint64_t state = 99;
  for (int i = 0; i < 15; ++i) {
    Station s = base.truth.front();
    s.utime = i * 1'000'000;
    const Eigen::Vector3d w(StandardNormal(&state), StandardNormal(&state), StandardNormal(&state));
    const Eigen::Vector3d v(StandardNormal(&state), StandardNormal(&state), StandardNormal(&state));
    s.T_base_ee.linear() = s.T_base_ee.linear() * ExpSO3(0.0005 * w);
    s.T_base_ee.translation() += 0.0005 * v;
    still.push_back(s);
  }
  const Calibration c = CalibrateStations(still, base.setup, CalibrationOptions{});
  INFO(c.solution.message);
  CHECK(c.solution.status == HandEyeSolution::Status::kInsufficient);
  CHECK_FALSE(c.solution.observability.rotation);
}

TEST_CASE("eye-to-hand and unknown scale are screened alike", "[calibration]") {
  FamilyOptions fo;
  fo.setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  fo.stations = 15;
  fo.rot_noise_rad = 0.001;
  fo.trans_noise_m = 0.001;
  fo.camera_unit_m = GENERATE(1.0, 0.25);
  const SyntheticDataset data = MakeFamilyDataset(fo, 3);
  std::vector<Station> stations = data.stations;
  stations[4].T_base_ee.translation().x() += 1.0;
  CalibrationOptions options;
  options.solver.known_scale = fo.camera_unit_m == 1.0;
  const Calibration c = CalibrateStations(stations, data.setup, options);
  INFO(c.solution.message);
  REQUIRE(c.solution.status == HandEyeSolution::Status::kFull);
  CHECK(RejectedIndices(c) == std::vector<int>{4});
  CHECK_THAT(c.solution.X, IsometryNear(data.X, 0.5 * kDeg, 0.01));
}

TEST_CASE("CalibrateLinear is the joint linear solution, judged by Table 1 and the bounds only",
          "[calibration]") {
  const SyntheticDataset exact = [] {
    ProtocolOptions po;
    po.stations = 8;
    po.noise_scale = 0.0;
    return MakeProtocolDataset(po, 4);
  }();
  const Calibration linear = CalibrateLinear(exact.stations, exact.setup, CalibrationOptions{});
  CHECK(linear.method == "joint");
  CHECK_FALSE(linear.refined);
  CHECK(linear.used.size() == 8);
  CHECK(linear.solution.status == HandEyeSolution::Status::kFull);
  CHECK_THAT(linear.solution.X, IsometryNear(exact.X, kExactTol, kExactTol));

  // A gross station is not screened here: the linear solution follows it, which is why the
  // caller tests new stations first (AgreesWithCalibration).
  const SyntheticDataset noisy = Protocol(4);
  std::vector<Station> corrupted = noisy.stations;
  corrupted[3].T_base_ee.translation().x() += 2.0;
  const Calibration screened = CalibrateStations(corrupted, noisy.setup, CalibrationOptions{});
  const Calibration unscreened = CalibrateLinear(corrupted, noisy.setup, CalibrationOptions{});
  CHECK(TranslationError(unscreened.solution.X, noisy.X) > 5.0 * TranslationError(screened.solution.X, noisy.X));

  CHECK(CalibrateLinear({noisy.stations[0], noisy.stations[1]}, noisy.setup, CalibrationOptions{})
            .solution.status == HandEyeSolution::Status::kInsufficient);
}

TEST_CASE("AgreesWithCalibration passes a station of the same world and fails a wrong one",
          "[calibration]") {
  const SyntheticDataset d = Protocol(9, 16);
  const std::vector<Station> first(d.stations.begin(), d.stations.begin() + 15);
  const Calibration cal = CalibrateStations(first, d.setup, CalibrationOptions{});
  REQUIRE(cal.refined);
  CHECK(AgreesWithCalibration(d.stations[15], d.setup, cal, CalibrationOptions{}));
  Station shifted = d.stations[15];
  shifted.T_base_ee.translation().y() += 0.3;
  CHECK_FALSE(AgreesWithCalibration(shifted, d.setup, cal, CalibrationOptions{}));
  Station turned = d.stations[15];
  turned.T_cam_ref.linear() = turned.T_cam_ref.linear() * ExpSO3(Eigen::Vector3d(0.0, 0.0, 30.0 * kDeg));
  CHECK_FALSE(AgreesWithCalibration(turned, d.setup, cal, CalibrationOptions{}));
  // Nothing to test against: not refined, or the scale unknown.
  Calibration unrefined = cal;
  unrefined.refined = false;
  CHECK_FALSE(AgreesWithCalibration(d.stations[15], d.setup, unrefined, CalibrationOptions{}));
  CalibrationOptions unknown_scale;
  unknown_scale.solver.known_scale = false;
  CHECK_FALSE(AgreesWithCalibration(d.stations[15], d.setup, cal, unknown_scale));
}

// Unknown scale, two reconstruction segments, each in its own world frame with its own unit
// (a tracking loss restarted the reconstruction): the consensus, the refinement and the
// station test each hold one reference frame per segment, so every station is used, and a
// station of the second segment that is wrong is still found.
TEST_CASE("two segments with their own world frames and scales calibrate together",
          "[calibration]") {
  const SyntheticDataset d = Protocol(21, 24);
  std::vector<Station> stations = d.stations;
  Eigen::Isometry3d W = Eigen::Isometry3d::Identity();  // T_ref_world of the second segment
  W.linear() = ExpSO3(Eigen::Vector3d(0.4, -0.9, 0.3));
  W.translation() = Eigen::Vector3d(0.3, -0.2, 0.5);
  const double units[2] = {0.05, 0.08};  // metres per camera unit
  for (size_t i = 0; i < stations.size(); ++i) {
    Station& s = stations[i];
    s.segment = i < 12 ? 0 : 1;
    if (s.segment == 1) s.T_cam_ref = s.T_cam_ref * W;
    s.T_cam_ref.translation() /= units[s.segment];
  }
  CalibrationOptions options;
  options.solver.known_scale = false;
  const Calibration cal = CalibrateStations(stations, d.setup, options);
  INFO(cal.solution.message);
  CHECK(cal.refined);
  CHECK(cal.used.size() == stations.size());
  CHECK(cal.solution.status == HandEyeSolution::Status::kFull);
  REQUIRE(cal.solution.scales.size() == 2);
  CHECK(cal.solution.scales[0] == Approx(units[0]).epsilon(0.05));
  CHECK(cal.solution.scales[1] == Approx(units[1]).epsilon(0.05));
  // The linear solution's error at this noise; the refinement's is smaller.
  CHECK(RotationError(cal.solution.X, d.X) < 0.5 * kDeg);
  CHECK(TranslationError(cal.solution.X, d.X) < 0.02);
  // A third segment of two stations cannot fit its scale and frame: left out, and said why.
  std::vector<Station> thin = stations;
  for (const int i : {22, 23}) {
    thin[static_cast<size_t>(i)].segment = 2;
    thin[static_cast<size_t>(i)].T_cam_ref.translation() *= 1.5;
  }
  const Calibration without_thin = CalibrateStations(thin, d.setup, options);
  CHECK(RejectedIndices(without_thin) == std::vector<int>{22, 23});
  for (const RejectedStation& r : without_thin.rejected) CHECK_THAT(r.reason, Catch::Contains("fewer than 3"));
  CHECK(without_thin.solution.scales.size() == 2);
  // A station of the second segment whose camera turned 20 degrees is rejected alone.
  std::vector<Station> bad = stations;
  bad[18].T_cam_ref.linear() = bad[18].T_cam_ref.linear() * ExpSO3(Eigen::Vector3d(0.0, 20.0 * kDeg, 0.0));
  const Calibration rejected = CalibrateStations(bad, d.setup, options);
  CHECK(RejectedIndices(rejected) == std::vector<int>{18});
}

// Protocol stations whose camera poses carry anisotropic, rotation-translation-correlated
// noise, each station its own: T_cam_ref perturbed by n = pixel_sigma L z (z standard normal)
// and Station::camera_covariance = L L^T, as a detector's pose fit would report it. The
// shapes are random but realistic in kind: per-axis sigmas spread over a factor 10 (depth
// worst), rotation about the optical axis correlated with the translation across it.
SyntheticDataset ShapedProtocol(uint64_t seed, double pixel_sigma) {
  ProtocolOptions po;
  po.stations = 15;
  po.camera_rot_noise_rad = 0.0;
  po.camera_trans_noise_m = 0.0;
  SyntheticDataset data = MakeProtocolDataset(po, seed);
  uint64_t state = seed * 7919 + 17;
  for (Station& s : data.stations) {
    Eigen::Matrix<double, 6, 6> L = Eigen::Matrix<double, 6, 6>::Zero();
    for (int k = 0; k < 6; ++k) {
      const double spread = std::pow(10.0, Uniform01(&state));  // 1 .. 10
      L(k, k) = (k < 3 ? 0.0008 : 0.0015) * spread * (k == 5 ? 3.0 : 1.0);
      for (int j = 0; j < k; ++j) L(k, j) = 0.6 * L(k, k) * (2.0 * Uniform01(&state) - 1.0);
    }
    Eigen::Matrix<double, 6, 1> z;
    for (int k = 0; k < 6; ++k) z(k) = StandardNormal(&state);
    const Eigen::Matrix<double, 6, 1> n = pixel_sigma * L * z;
    s.T_cam_ref.linear() = s.T_cam_ref.linear() * ExpSO3(n.head<3>());
    s.T_cam_ref.translation() += n.tail<3>();
    s.camera_covariance = L * L.transpose();
  }
  return data;
}

TEST_CASE("with the detector's camera covariance per station the published covariance is "
          "calibrated",
          "[calibration][covariance]") {
  constexpr int kTrials = 120;
  const double inside_bound = ChiSquareQuantile(0.99, 6);
  double shaped_sum = 0.0;
  double isotropic_sum = 0.0;
  int shaped_inside = 0;
  int isotropic_inside = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const SyntheticDataset data = ShapedProtocol(2000 + static_cast<uint64_t>(trial), 0.7);
    const Calibration shaped = CalibrateStations(data.stations, data.setup, CalibrationOptions{});
    INFO(shaped.solution.message);
    REQUIRE(shaped.solution.status == HandEyeSolution::Status::kFull);
    REQUIRE(shaped.noise.camera_pixel_sigma > 0.0);
    std::vector<Station> plain = data.stations;
    for (Station& s : plain) s.camera_covariance.setZero();
    const Calibration isotropic = CalibrateStations(plain, data.setup, CalibrationOptions{});
    REQUIRE(isotropic.noise.camera_pixel_sigma == 0.0);
    const double a = test::Nees(shaped.solution.X, data.X, shaped.solution.covariance);
    shaped_sum += a;
    if (a <= inside_bound) ++shaped_inside;
    if (isotropic.solution.status == HandEyeSolution::Status::kFull) {
      const double b = test::Nees(isotropic.solution.X, data.X, isotropic.solution.covariance);
      isotropic_sum += b;
      if (b <= inside_bound) ++isotropic_inside;
    }
  }
  const double shaped_mean = shaped_sum / kTrials;
  const double isotropic_mean = isotropic_sum / kTrials;
  INFO("shaped: mean NEES " << shaped_mean << ", inside " << shaped_inside << " / " << kTrials
                            << "; isotropic: mean NEES " << isotropic_mean << ", inside "
                            << isotropic_inside);
  CHECK(shaped_mean >= 4.5);
  CHECK(shaped_mean <= 8.0);
  CHECK(shaped_inside >= 0.95 * kTrials);
}

// Camera errors the stations share, as a reconstruction's poses share its structure's: per
// station G_i c plus its own, c one standard normal 6-vector per trial and the G_i random,
// handed in as a joint covariance that weights the fit (detected corners'). The screening
// judges the station-by-station fit, whose test whitens each station on its own: it rejects
// the same stations as without the weighting, as rarely (a test of the weighted fit would
// reject many, since that fit moves the reference frame along the shared error), and the
// published covariance, the weighted fit's, holds. Measured (2026-12-17): 2 stations of 900
// rejected; mean NEES 4.5 (6 when exact; the robot noise, fitted station by station, comes
// out larger), the weighted fit's mean squared translation error 0.15 of the unweighted's.
TEST_CASE("with a joint camera covariance that weights the fit every station is kept and the "
          "covariance is calibrated",
          "[calibration][covariance]") {
  ProtocolOptions po;
  po.stations = 15;
  po.camera_rot_noise_rad = 0.0;
  po.camera_trans_noise_m = 0.0;
  constexpr int kTrials = 60;
  const double rot = 0.002, trans = 0.005, own = 0.3;
  double nees_sum = 0.0, weighted_sq = 0.0, plain_sq = 0.0;
  size_t rejected = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    const SyntheticDataset data = MakeProtocolDataset(po, 3000 + static_cast<uint64_t>(trial));
    const int n = static_cast<int>(data.stations.size());
    uint64_t state = 11 + static_cast<uint64_t>(trial);
    CameraPoseCovariance joint = test::SharedCameraCovariance(n, rot, trans, own, &state);
    Eigen::VectorXd z(6 * n);
    for (int k = 0; k < 6 * n; ++k) z(k) = StandardNormal(&state);
    const Eigen::VectorXd e = joint.covariance.llt().matrixL() * z;
    std::vector<Station> stations = data.stations;
    for (int i = 0; i < n; ++i) {
      Station& s = stations[static_cast<size_t>(i)];
      s.utime = i;
      s.T_cam_ref.linear() = s.T_cam_ref.linear() * ExpSO3(e.segment<3>(6 * i));
      s.T_cam_ref.translation() += e.segment<3>(6 * i + 3);
    }
    const Calibration plain = CalibrateStations(stations, data.setup, CalibrationOptions{}, {joint});
    joint.weights_fit = true;
    const Calibration weighted = CalibrateStations(stations, data.setup, CalibrationOptions{}, {joint});
    INFO("trial " << trial << ": " << weighted.solution.message);
    REQUIRE(weighted.solution.status == HandEyeSolution::Status::kFull);
    CHECK(RejectedIndices(weighted) == RejectedIndices(plain));
    rejected += RejectedIndices(weighted).size();
    if (trial == 0) {  // the weighting can be turned off
      CalibrationOptions off;
      off.refinement.generalised = false;
      const Calibration unweighted = CalibrateStations(stations, data.setup, off, {joint});
      CHECK(RotationError(unweighted.solution.X, plain.solution.X) < 1e-9);
      CHECK(TranslationError(unweighted.solution.X, plain.solution.X) < 1e-12);
      CHECK(RotationError(weighted.solution.X, plain.solution.X) > 1e-6);
    }
    nees_sum += test::Nees(weighted.solution.X, data.X, weighted.solution.covariance);
    weighted_sq += std::pow(TranslationError(weighted.solution.X, data.X), 2);
    plain_sq += std::pow(TranslationError(plain.solution.X, data.X), 2);
  }
  INFO("mean NEES " << nees_sum / kTrials << "; weighted / plain mean squared translation error "
                    << weighted_sq / plain_sq << "; " << rejected << " stations rejected");
  CHECK(rejected <= kTrials * 15 / 100);
  CHECK(nees_sum / kTrials >= 3.5);
  CHECK(nees_sum / kTrials <= 8.0);
  CHECK(weighted_sq < 0.7 * plain_sq);
}

TEST_CASE("with camera covariances the same data in millimetres give the same rotation and "
          "1000x the translation",
          "[calibration][units]") {
  const SyntheticDataset m = ShapedProtocol(31, 0.7);
  std::vector<Station> mm = m.stations;
  Eigen::Matrix<double, 6, 6> D = Eigen::Matrix<double, 6, 6>::Identity();
  D.bottomRightCorner<3, 3>() *= 1000.0;
  for (Station& s : mm) {
    s.T_base_ee.translation() *= 1000.0;
    s.T_cam_ref.translation() *= 1000.0;
    s.camera_covariance = D * s.camera_covariance * D;
  }
  const Calibration a = CalibrateStations(m.stations, m.setup, CalibrationOptions{});
  const Calibration b = CalibrateStations(mm, m.setup, CalibrationOptions{});
  REQUIRE(a.solution.status == HandEyeSolution::Status::kFull);
  REQUIRE(b.solution.status == HandEyeSolution::Status::kFull);
  CHECK(RotationError(a.solution.X, b.solution.X) < 1e-3 * kDeg);
  CHECK((b.solution.X.translation() / 1000.0 - a.solution.X.translation()).norm() <
        1e-4 * a.solution.X.translation().norm());
  CHECK(std::abs(a.noise.camera_pixel_sigma - b.noise.camera_pixel_sigma) <
        1e-4 * a.noise.camera_pixel_sigma);
}

}  // namespace
}  // namespace handeye::core
