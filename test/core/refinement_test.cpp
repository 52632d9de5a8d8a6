#include "handeye/core/refinement.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>
#include <Eigen/Cholesky>

#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"
#include "support/shared_errors.h"

namespace handeye::core {
namespace {

using test::IsMatrixNear;
using test::IsometryNear;
using test::RotationError;
using test::TranslationError;

constexpr double kDeg = M_PI / 180.0;

// Central differences with h = 1e-6 on residuals of size ~1 (rad, m): truncation ~1e-12,
// rounding ~1e-16 * 5 / 1e-6 ~ 5e-10 for camera translations of ~5 units.
constexpr double kJacobianStep = 1e-6;
constexpr double kJacobianTol = 1e-7;
// Exact data: the optimum is the truth and LM converges quadratically to rounding.
constexpr double kExactTol = 1e-9;

Eigen::Vector3d RandomUnitVector(uint64_t* state) {
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(StandardNormal(state), StandardNormal(state), StandardNormal(state));
  } while (v.norm() < 1e-3);
  return v.normalized();
}

// The perturbation RefineHandEye uses for X and Z: (R Exp(w), t + R v).
Eigen::Isometry3d RetractRight(const Eigen::Isometry3d& T, const Vector6d& d) {
  Eigen::Isometry3d out = T;
  out.linear() = T.linear() * ExpSO3(d.head<3>());
  out.translation() = T.translation() + T.linear() * d.tail<3>();
  return out;
}

// The perturbation of measured poses: (R Exp(w), t + v).
Eigen::Isometry3d RetractMeasured(const Eigen::Isometry3d& T, const Vector6d& d) {
  Eigen::Isometry3d out = T;
  out.linear() = T.linear() * ExpSO3(d.head<3>());
  out.translation() = T.translation() + d.tail<3>();
  return out;
}

// T rotated by `angle_rad` about a random axis and moved by `trans_m` in a random direction.
Eigen::Isometry3d Perturb(const Eigen::Isometry3d& T, double angle_rad, double trans_m,
                          uint64_t* state) {
  Vector6d d;
  d.head<3>() = angle_rad * RandomUnitVector(state);
  d.tail<3>() = trans_m * RandomUnitVector(state);
  return RetractMeasured(T, d);
}

// d with X_true = X_est Exp(d) to first order: the error in the covariance's convention.
Vector6d RightError(const Eigen::Isometry3d& X_est, const Eigen::Isometry3d& X_true) {
  Vector6d d;
  d.head<3>() = LogSO3(X_est.linear().transpose() * X_true.linear());
  d.tail<3>() = X_est.linear().transpose() * (X_true.translation() - X_est.translation());
  return d;
}

// Park and Martin's linear solution over all pairs: R_X from the Procrustes fit of the
// rotation vectors (log R_A = R_X log R_B), then t_X from (R_A - I) t_X = R_X t_B - t_A.
Eigen::Isometry3d ParkSeed(const std::vector<Station>& stations, Setup setup) {
  const std::vector<MotionPair> pairs = MakePairs(setup, stations, PairPolicy::kAll);
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (const MotionPair& p : pairs) {
    M += LogSO3(p.A.linear()) * LogSO3(p.B.linear()).transpose();
  }
  const Eigen::Matrix3d R_X = ProjectToSO3(M);
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const MotionPair& p : pairs) {
    const Eigen::Matrix3d C = p.A.linear() - Eigen::Matrix3d::Identity();
    N += C.transpose() * C;
    b += C.transpose() * (R_X * p.B.translation() - p.A.translation());
  }
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R_X;
  X.translation() = N.ldlt().solve(b);
  return X;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t m = v.size() / 2;
  return v.size() % 2 == 1 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

double Mean(const std::vector<double>& v) {
  double sum = 0.0;
  for (double x : v) sum += x;
  return sum / static_cast<double>(v.size());
}

// Unknown-scale data: stations split into three segments, each with its own camera unit.
struct ScaledData {
  std::vector<Station> stations;
  std::vector<double> scales;  // truth, metres per camera unit, by segment id
};

ScaledData SplitIntoSegments(const SyntheticDataset& data, double camera_unit_m) {
  const double factors[3] = {1.0, 1.7, 0.6};
  ScaledData out;
  out.stations = data.stations;
  for (size_t i = 0; i < out.stations.size(); ++i) {
    const int k = static_cast<int>(i % 3);
    out.stations[i].segment = 10 * k;  // ids need not be contiguous
    out.stations[i].T_cam_ref.translation() /= factors[k];
  }
  for (double f : factors) out.scales.push_back(camera_unit_m * f);
  return out;
}

TEST_CASE("Station residual Jacobians match central differences", "[refinement]") {
  const int seed = GENERATE(range(0, 8));
  const Setup setup = (seed % 2 == 0) ? Setup::kEyeInHand : Setup::kEyeToHand;
  FamilyOptions fo;
  fo.setup = setup;
  fo.rot_noise_rad = 0.01;
  fo.trans_noise_m = 0.01;
  fo.camera_unit_m = 0.2;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed));
  uint64_t state = static_cast<uint64_t>(seed) + 1000;
  // Away from the optimum, so that the rotation residual and its Jacobian are not trivial.
  const Eigen::Isometry3d X = Perturb(data.X, 0.2, 0.05, &state);
  const Eigen::Isometry3d Z = Perturb(data.Z, 0.2, 0.05, &state);
  const double scale = 0.2 * 1.1;
  const Station& station = data.stations[static_cast<size_t>(seed) % data.stations.size()];
  const PoseNoise noise;
  const StationResidual at = EvaluateStationResidual(station, setup, X, Z, scale, noise);
  REQUIRE(at.residual.head<3>().norm() > 0.05);

  auto residual = [&](const Station& s, const Eigen::Isometry3d& X_, const Eigen::Isometry3d& Z_,
                      double scale_) {
    return EvaluateStationResidual(s, setup, X_, Z_, scale_, noise).residual;
  };
  Matrix6d num_X;
  Matrix6d num_Z;
  Matrix6d num_robot;
  Matrix6d num_camera;
  for (int k = 0; k < 6; ++k) {
    const Vector6d e = kJacobianStep * Vector6d::Unit(k);
    const double h2 = 2.0 * kJacobianStep;
    num_X.col(k) = (residual(station, RetractRight(X, e), Z, scale) -
                    residual(station, RetractRight(X, -e), Z, scale)) / h2;
    num_Z.col(k) = (residual(station, X, RetractRight(Z, e), scale) -
                    residual(station, X, RetractRight(Z, -e), scale)) / h2;
    Station plus = station;
    Station minus = station;
    plus.T_base_ee = RetractMeasured(station.T_base_ee, e);
    minus.T_base_ee = RetractMeasured(station.T_base_ee, -e);
    num_robot.col(k) = (residual(plus, X, Z, scale) - residual(minus, X, Z, scale)) / h2;
    plus = station;
    minus = station;
    plus.T_cam_ref = RetractMeasured(station.T_cam_ref, e);
    minus.T_cam_ref = RetractMeasured(station.T_cam_ref, -e);
    num_camera.col(k) = (residual(plus, X, Z, scale) - residual(minus, X, Z, scale)) / h2;
  }
  const Vector6d num_scale = (residual(station, X, Z, scale + kJacobianStep) -
                              residual(station, X, Z, scale - kJacobianStep)) /
                             (2.0 * kJacobianStep);
  CHECK_THAT(at.J_X, IsMatrixNear(num_X, kJacobianTol));
  CHECK_THAT(at.J_Z, IsMatrixNear(num_Z, kJacobianTol));
  CHECK_THAT(at.J_scale, IsMatrixNear(num_scale, kJacobianTol));
  CHECK_THAT(at.J_robot, IsMatrixNear(num_robot, kJacobianTol));
  CHECK_THAT(at.J_camera, IsMatrixNear(num_camera, kJacobianTol));

  // The covariance is the documented propagation of the four noise sigmas.
  Vector6d robot_var;
  robot_var << Eigen::Vector3d::Constant(noise.robot_rot_rad * noise.robot_rot_rad),
      Eigen::Vector3d::Constant(noise.robot_trans_m * noise.robot_trans_m);
  Vector6d camera_var;
  const double camera_trans_units = noise.camera_trans_m / scale;
  camera_var << Eigen::Vector3d::Constant(noise.camera_rot_rad * noise.camera_rot_rad),
      Eigen::Vector3d::Constant(camera_trans_units * camera_trans_units);
  const Matrix6d expected = at.J_robot * robot_var.asDiagonal() * at.J_robot.transpose() +
                            at.J_camera * camera_var.asDiagonal() * at.J_camera.transpose();
  // Products of O(1) matrices scaled by variances of ~1e-5: rounding is ~1e-20.
  CHECK_THAT(at.covariance, IsMatrixNear(expected, 1e-18));

  // At the truth the exact station has no residual.
  const Station& exact = data.truth[static_cast<size_t>(seed) % data.truth.size()];
  const StationResidual zero = EvaluateStationResidual(exact, setup, data.X, data.Z, 0.2, noise);
  CHECK_THAT(zero.residual, IsMatrixNear(Vector6d::Zero().eval(), kExactTol));
}

TEST_CASE("Exact data: refinement recovers the truth from a perturbed seed", "[refinement]") {
  const int seed = GENERATE(range(0, 10));
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const bool unknown_scale = GENERATE(false, true);
  FamilyOptions fo;
  fo.setup = setup;
  fo.camera_unit_m = unknown_scale ? 0.05 : 1.0;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed));
  std::vector<Station> stations = data.stations;
  std::vector<double> truth_scales;
  std::vector<double> scales0;
  if (unknown_scale) {
    const ScaledData scaled = SplitIntoSegments(data, fo.camera_unit_m);
    stations = scaled.stations;
    truth_scales = scaled.scales;
    for (size_t k = 0; k < truth_scales.size(); ++k) {
      scales0.push_back(truth_scales[k] * (k % 2 == 0 ? 1.1 : 0.9));
    }
  }
  uint64_t state = static_cast<uint64_t>(seed) + 77;
  const Eigen::Isometry3d X0 = Perturb(data.X, 5.0 * kDeg, 0.05, &state);
  INFO("seed " << seed << (setup == Setup::kEyeInHand ? " eye-in-hand" : " eye-to-hand")
               << (unknown_scale ? " unknown scale" : " metric"));

  const RefinementResult r = RefineHandEye(stations, setup, X0, scales0, RefinementOptions{});
  INFO(r.message);
  CHECK(r.status == RefinementResult::Status::kConverged);
  CHECK_THAT(r.X, IsometryNear(data.X, kExactTol, kExactTol));
  CHECK_THAT(r.Z, IsometryNear(data.Z, kExactTol, kExactTol));
  REQUIRE(r.scales.size() == truth_scales.size());
  for (size_t k = 0; k < truth_scales.size(); ++k) {
    CHECK(r.scales[k] == Approx(truth_scales[k]).epsilon(kExactTol));
  }
  CHECK(r.final_cost < r.initial_cost);
  CHECK(r.outliers == 0);
  CHECK(r.rotation_deg_rms < kExactTol);
  CHECK(r.translation_m_rms < kExactTol);
}

// Each reconstruction segment has its own world frame: segment k's camera poses are relative
// to W_k, so its reference pose is Z W_k. The refinement fits one Z per segment.
TEST_CASE("Exact data, segments with their own world frames: X, every Z and every scale",
          "[refinement]") {
  const int seed = GENERATE(range(0, 5));
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  FamilyOptions fo;
  fo.setup = setup;
  fo.camera_unit_m = 0.05;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed));
  ScaledData scaled = SplitIntoSegments(data, fo.camera_unit_m);
  uint64_t state = static_cast<uint64_t>(seed) + 177;
  std::vector<Eigen::Isometry3d> worlds;  // T_ref_world of segment k (ids 0, 10, 20)
  for (int k = 0; k < 3; ++k) {
    Eigen::Isometry3d W = Perturb(Eigen::Isometry3d::Identity(), 40.0 * kDeg, 0.5, &state);
    W.translation() /= fo.camera_unit_m;  // in the segment's camera unit ...
    worlds.push_back(W);
  }
  const double factors[3] = {1.0, 1.7, 0.6};
  for (Station& s : scaled.stations) {
    const int k = s.segment / 10;
    Eigen::Isometry3d W = worlds[static_cast<size_t>(k)];
    W.translation() /= factors[k];  // ... of that segment
    s.T_cam_ref = s.T_cam_ref * W;
  }
  std::vector<double> scales0;
  for (size_t k = 0; k < scaled.scales.size(); ++k) scales0.push_back(scaled.scales[k] * (k % 2 == 0 ? 1.1 : 0.9));
  const Eigen::Isometry3d X0 = Perturb(data.X, 5.0 * kDeg, 0.05, &state);
  const RefinementResult r = RefineHandEye(scaled.stations, setup, X0, scales0, RefinementOptions{});
  INFO("seed " << seed << ": " << r.message);
  CHECK(r.status == RefinementResult::Status::kConverged);
  CHECK_THAT(r.X, IsometryNear(data.X, kExactTol, kExactTol));
  REQUIRE(r.Zs.size() == 3);
  for (int k = 0; k < 3; ++k) {
    Eigen::Isometry3d W = worlds[static_cast<size_t>(k)];
    W.translation() *= fo.camera_unit_m;  // metres
    CHECK_THAT(r.Zs[static_cast<size_t>(k)], IsometryNear(data.Z * W, kExactTol, kExactTol));
    CHECK(r.scales[static_cast<size_t>(k)] == Approx(scaled.scales[static_cast<size_t>(k)]).epsilon(kExactTol));
  }
  CHECK(r.scale_stddevs.size() == 3);
}

// The OpenCV regression protocol at 1x noise, 10 stations. Measured medians over these 100
// seeds (eye-in-hand; eye-to-hand alike): Park's seed 0.169 deg / 11.4 mm, refined
// 0.093 deg / 8.9 mm. The bounds leave ~30 % margin over the refined figures.
constexpr int kProtocolSeeds = 100;
constexpr double kMedianRotationBoundDeg = 0.12;
constexpr double kMedianTranslationBoundM = 0.011;

// One protocol data set, Park's seed from it and the refinement from that seed.
struct ProtocolRun {
  SyntheticDataset data;
  Eigen::Isometry3d X0;
  RefinementResult result;
};

ProtocolRun RunProtocol(Setup setup, uint64_t seed) {
  ProtocolOptions po;
  po.setup = setup;
  ProtocolRun run;
  run.data = MakeProtocolDataset(po, seed);
  run.X0 = ParkSeed(run.data.stations, setup);
  run.result = RefineHandEye(run.data.stations, setup, run.X0, {}, RefinementOptions{});
  return run;
}

TEST_CASE("Noisy protocol: refinement beats its linear seed", "[refinement]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  std::vector<double> seed_rot_deg;
  std::vector<double> seed_trans_m;
  std::vector<double> rot_deg;
  std::vector<double> trans_m;
  for (int seed = 0; seed < kProtocolSeeds; ++seed) {
    const ProtocolRun run = RunProtocol(setup, static_cast<uint64_t>(seed));
    INFO("seed " << seed << ": " << run.result.message);
    REQUIRE(run.result.status == RefinementResult::Status::kConverged);
    seed_rot_deg.push_back(RotationError(run.X0, run.data.X) / kDeg);
    seed_trans_m.push_back(TranslationError(run.X0, run.data.X));
    rot_deg.push_back(RotationError(run.result.X, run.data.X) / kDeg);
    trans_m.push_back(TranslationError(run.result.X, run.data.X));
  }
  INFO((setup == Setup::kEyeInHand ? "eye-in-hand" : "eye-to-hand")
       << ": Park seed median " << Median(seed_rot_deg) << " deg / " << Median(seed_trans_m)
       << " m, mean " << Mean(seed_rot_deg) << " deg / " << Mean(seed_trans_m)
       << " m; refined median " << Median(rot_deg) << " deg / " << Median(trans_m) << " m, mean "
       << Mean(rot_deg) << " deg / " << Mean(trans_m) << " m");
  CHECK(Mean(rot_deg) < Mean(seed_rot_deg));
  CHECK(Mean(trans_m) < Mean(seed_trans_m));
  CHECK(Median(rot_deg) < Median(seed_rot_deg));
  CHECK(Median(trans_m) < Median(seed_trans_m));
  CHECK(Median(rot_deg) < kMedianRotationBoundDeg);
  CHECK(Median(trans_m) < kMedianTranslationBoundM);
}

// With the covariance scaled by the variance factor over dof = 6 * 10 - 12 = 48, the squared
// Mahalanobis error of X is 6 F(6, 48) distributed: mean 6 * 48 / 46 = 6.26, standard
// deviation 3.9, so 0.23 for the mean of 300 seeds. The tolerance of 1.0 (over 4 standard
// errors) still fails a covariance off by 30 % in scale.
constexpr int kConsistencySeeds = 300;
constexpr double kExpectedMahalanobis = 6.0 * 48.0 / 46.0;
constexpr double kMahalanobisTol = 1.0;
// The variance factor (final_cost / dof) averages to 1 when the stated noise is the true
// noise; its mean over 300 seeds has standard error sqrt(2 / 48 / 300) = 0.012. The
// tolerance also allows for the linearised robot-noise marginal and the isotropic model of
// Rodrigues noise.
constexpr double kVarianceFactorTol = 0.1;

TEST_CASE("Noisy protocol: the covariance of X is consistent with its error", "[refinement]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  std::vector<double> mahalanobis;
  std::vector<double> variance_factor;
  for (int seed = 0; seed < kConsistencySeeds; ++seed) {
    // Seeds disjoint from the accuracy test's.
    const ProtocolRun run = RunProtocol(setup, static_cast<uint64_t>(seed) + 5000);
    const RefinementResult& r = run.result;
    INFO("seed " << seed << ": " << r.message);
    REQUIRE(r.usable());
    const Vector6d e = RightError(r.X, run.data.X);
    mahalanobis.push_back(e.dot(r.covariance.ldlt().solve(e)));
    variance_factor.push_back(r.final_cost / 48.0);
  }
  INFO("mean squared Mahalanobis error " << Mean(mahalanobis) << ", mean variance factor "
                                         << Mean(variance_factor));
  CHECK(Mean(mahalanobis) == Approx(kExpectedMahalanobis).margin(kMahalanobisTol));
  CHECK(Mean(variance_factor) == Approx(1.0).margin(kVarianceFactorTol));
}

// A draw from N(0, L L^T).
Eigen::VectorXd DrawCorrelated(const Eigen::MatrixXd& L, uint64_t* state) {
  Eigen::VectorXd z(L.cols());
  for (Eigen::Index k = 0; k < z.size(); ++k) z(k) = StandardNormal(state);
  return L * z;
}

// `truth` with station i's camera pose perturbed by e's i-th 6-vector and its utime i (the
// joint covariances below name the stations by index).
std::vector<Station> WithCameraErrors(std::vector<Station> truth, const Eigen::VectorXd& e) {
  for (size_t i = 0; i < truth.size(); ++i) {
    truth[i].utime = static_cast<int64_t>(i);
    truth[i].T_cam_ref = RetractMeasured(truth[i].T_cam_ref, e.segment<6>(6 * static_cast<Eigen::Index>(i)));
  }
  return truth;
}

// Twelve stations of the protocol without noise: the tests add their own camera errors.
SyntheticDataset TwelveExactStations(uint64_t seed) {
  ProtocolOptions po;
  po.noise_scale = 0.0;
  po.stations = 12;
  return MakeProtocolDataset(po, seed);
}

// Camera errors correlated across stations (a reconstruction's: every pose rests on the same
// points): drawn from a joint covariance, correlation 0.7 between any two stations, over 300
// trials on one set of exact stations. The sandwich over that covariance predicts the spread
// of X (measured 2026-12-17: 1.06 times the observed variance in rotation and translation),
// and the misfit of the residuals against it is chi-square per degree of freedom: about 1,
// and about 4 when the errors are twice what the covariance says.
TEST_CASE("Correlated camera errors: the sandwich covariance of X predicts its spread", "[refinement]") {
  const SyntheticDataset data = TwelveExactStations(4242);
  const int n = static_cast<int>(data.stations.size());
  const double rot = 0.002, trans = 0.005, rho = 0.7;
  CameraPoseCovariance joint;
  joint.covariance = Eigen::MatrixXd::Zero(6 * n, 6 * n);
  for (int i = 0; i < n; ++i) {
    joint.utimes.push_back(i);
    for (int j = 0; j < n; ++j) {
      const double c = i == j ? 1.0 : rho;
      for (int k = 0; k < 6; ++k) joint.covariance(6 * i + k, 6 * j + k) = c * (k < 3 ? rot * rot : trans * trans);
    }
  }
  const Eigen::MatrixXd L = joint.covariance.llt().matrixL();
  RefinementOptions ro;
  ro.estimate_noise = false;
  ro.loss = RefinementOptions::Loss::kNone;
  ro.noise = {1e-7, 1e-7, rot, trans, 0.0};
  uint64_t state = 99;
  Matrix6d spread = Matrix6d::Zero(), sandwich = Matrix6d::Zero();
  double misfit = 0.0, misfit_doubled = 0.0;
  constexpr int kTrials = 300;
  for (int t = 0; t < kTrials; ++t) {
    const Eigen::VectorXd e = DrawCorrelated(L, &state);
    const std::vector<Station> stations = WithCameraErrors(data.truth, e);
    const RefinementResult with = RefineHandEye(stations, data.setup, data.X, {}, ro, {joint});
    REQUIRE(with.usable());
    REQUIRE(with.correlated_stations == n);
    const Vector6d d = RightError(with.X, data.X);
    spread += d * d.transpose() / kTrials;
    sandwich += with.covariance / kTrials;
    misfit += with.correlated_variance_factor / kTrials;
    const std::vector<Station> doubled = WithCameraErrors(data.truth, 2.0 * e);
    misfit_doubled += RefineHandEye(doubled, data.setup, data.X, {}, ro, {joint}).correlated_variance_factor / kTrials;
  }
  // 60 degrees of freedom a trial: the mean of 300 has a standard error of 0.01.
  INFO("misfit " << misfit << ", with the errors doubled " << misfit_doubled);
  CHECK(misfit == Approx(1.0).margin(0.05));
  CHECK(misfit_doubled == Approx(4.0).margin(0.2));
  const double rot_ratio = sandwich.topLeftCorner<3, 3>().trace() / spread.topLeftCorner<3, 3>().trace();
  const double trans_ratio = sandwich.bottomRightCorner<3, 3>().trace() / spread.bottomRightCorner<3, 3>().trace();
  INFO("predicted / observed variance of X: rotation " << rot_ratio << ", translation " << trans_ratio);
  // 300 trials: the observed variance is within about 10 % (2 standard errors).
  CHECK(rot_ratio == Approx(1.0).margin(0.2));
  CHECK(trans_ratio == Approx(1.0).margin(0.2));
  // A joint covariance of the wrong size is refused.
  CameraPoseCovariance bad = joint;
  bad.utimes.pop_back();
  CHECK_THROWS_AS(RefineHandEye(data.truth, data.setup, data.X, {}, ro, {bad}), std::invalid_argument);
}

// Camera errors that the stations share as a reconstruction's do (a structure error moves
// every pose, each its own way): per station a small independent part plus G_i c, c one
// standard normal 6-vector per trial and G_i fixed random 6x6 matrices, over 300 trials on one
// set of exact stations. Fitted station by station (the joint covariance used for the
// covariance only) X takes much of c for its own error; weighted by the joint covariance
// (CameraPoseCovariance::weights_fit: generalised least squares) it spreads less (measured
// 2026-12-17: 0.085 of the variance in rotation, 0.11 in translation), and its covariance
// predicts that spread (1.07 and 1.03 times the observed variance; the station-by-station
// sandwich, 1.12 and 1.20).
TEST_CASE("Shared camera errors: weighting by their joint covariance narrows X, and its covariance holds",
          "[refinement]") {
  const SyntheticDataset data = TwelveExactStations(4243);
  const int n = static_cast<int>(data.stations.size());
  const double rot = 0.002, trans = 0.005, own = 0.3;
  uint64_t state = 7;
  const CameraPoseCovariance joint = test::SharedCameraCovariance(n, rot, trans, own, &state);
  CameraPoseCovariance model = joint;
  model.weights_fit = true;
  const Eigen::MatrixXd L = joint.covariance.llt().matrixL();
  RefinementOptions ro;
  ro.estimate_noise = false;
  ro.loss = RefinementOptions::Loss::kNone;
  ro.noise = {1e-7, 1e-7, rot, trans, 0.0};
  Matrix6d spread = Matrix6d::Zero(), predicted = Matrix6d::Zero();
  Matrix6d weighted_spread = Matrix6d::Zero(), weighted_predicted = Matrix6d::Zero();
  double weighted_misfit = 0.0;
  constexpr int kTrials = 300;
  for (int t = 0; t < kTrials; ++t) {
    const Eigen::VectorXd e = DrawCorrelated(L, &state);
    const std::vector<Station> stations = WithCameraErrors(data.truth, e);
    const RefinementResult plain = RefineHandEye(stations, data.setup, data.X, {}, ro, {joint});
    const RefinementResult weighted = RefineHandEye(stations, data.setup, data.X, {}, ro, {model});
    REQUIRE(plain.usable());
    REQUIRE(weighted.usable());
    REQUIRE(weighted.correlated_stations == n);
    const Vector6d d = RightError(plain.X, data.X);
    const Vector6d dw = RightError(weighted.X, data.X);
    spread += d * d.transpose() / kTrials;
    predicted += plain.covariance / kTrials;
    weighted_spread += dw * dw.transpose() / kTrials;
    weighted_predicted += weighted.covariance / kTrials;
    weighted_misfit += weighted.correlated_variance_factor / kTrials;
  }
  auto rotation = [](const Matrix6d& m) { return m.topLeftCorner<3, 3>().trace(); };
  auto translation = [](const Matrix6d& m) { return m.bottomRightCorner<3, 3>().trace(); };
  INFO("weighted / station by station, variance of X: rotation " << rotation(weighted_spread) / rotation(spread)
                                                                  << ", translation "
                                                                  << translation(weighted_spread) / translation(spread));
  INFO("predicted / observed: station by station " << rotation(predicted) / rotation(spread) << ", "
                                                   << translation(predicted) / translation(spread) << "; weighted "
                                                   << rotation(weighted_predicted) / rotation(weighted_spread) << ", "
                                                   << translation(weighted_predicted) / translation(weighted_spread)
                                                   << "; weighted misfit " << weighted_misfit);
  CHECK(rotation(weighted_spread) < 0.7 * rotation(spread));
  CHECK(translation(weighted_spread) < 0.7 * translation(spread));
  CHECK(rotation(weighted_predicted) / rotation(weighted_spread) == Approx(1.0).margin(0.2));
  CHECK(translation(weighted_predicted) / translation(weighted_spread) == Approx(1.0).margin(0.2));
  CHECK(weighted_misfit == Approx(1.0).margin(0.05));
}

// Unknown scale: 12 stations in two segments with their own camera units, seeded 3 deg and
// 5 cm off. dof = 72 - 12 - 2 = 58, so the mean is 6 * 58 / 56 = 6.21 with the same
// standard error (~0.23 over 300 seeds) and tolerance as above.
TEST_CASE("Noisy protocol, unknown scale: the marginal covariance of X is consistent",
          "[refinement]") {
  ProtocolOptions po;
  po.stations = 12;
  const double units_m[2] = {0.3, 0.1};
  std::vector<double> mahalanobis;
  for (int seed = 0; seed < kConsistencySeeds; ++seed) {
    SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed) + 9000);
    for (size_t i = 0; i < data.stations.size(); ++i) {
      data.stations[i].segment = static_cast<int>(i % 2);
      data.stations[i].T_cam_ref.translation() /= units_m[i % 2];
    }
    uint64_t state = static_cast<uint64_t>(seed);
    const Eigen::Isometry3d X0 = Perturb(data.X, 3.0 * kDeg, 0.05, &state);
    const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, X0,
                                             {1.05 * units_m[0], 0.95 * units_m[1]}, {});
    INFO("seed " << seed << ": " << r.message);
    REQUIRE(r.status == RefinementResult::Status::kConverged);
    const Vector6d e = RightError(r.X, data.X);
    mahalanobis.push_back(e.dot(r.covariance.ldlt().solve(e)));
  }
  INFO("mean squared Mahalanobis error " << Mean(mahalanobis));
  CHECK(Mean(mahalanobis) == Approx(6.0 * 58.0 / 56.0).margin(kMahalanobisTol));
}

// Two stations whose camera pose is off by 20 deg and 0.5 m. Measured over these seeds: the
// least-squares fit is 1.6-6.2 deg off, Huber stays within 0.52 deg / 51 mm (a gross outlier
// still pulls with the bounded force of a ~7-sigma residual), Cauchy within 0.22 deg / 32 mm.
constexpr double kRobustRotationTolRad = 0.7 * kDeg;
constexpr double kRobustTranslationTolM = 0.07;
constexpr double kLeastSquaresMinErrorRad = 1.0 * kDeg;

TEST_CASE("Robust losses reject gross outlier stations", "[refinement]") {
  const int seed = GENERATE(range(0, 10));
  SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, static_cast<uint64_t>(seed));
  uint64_t state = static_cast<uint64_t>(seed) + 1000;
  for (size_t i : {2, 7}) {
    Eigen::Isometry3d& T = data.stations[i].T_cam_ref;
    T.linear() = ExpSO3(20.0 * kDeg * RandomUnitVector(&state)) * T.linear();
    T.translation() += 0.5 * RandomUnitVector(&state);
  }
  // The linear seed sees the outliers too: it is typically several degrees off.
  const Eigen::Isometry3d X0 = ParkSeed(data.stations, Setup::kEyeInHand);
  INFO("seed " << seed);

  // The losses are judged with the noise given: estimated from residuals that a far seed and
  // the outliers dominate, it would be inflated until the outliers fit (CalibrateStations
  // screens stations by consensus before it estimates the noise).
  RefinementOptions options;
  options.estimate_noise = false;
  options.loss = RefinementOptions::Loss::kNone;
  const RefinementResult plain = RefineHandEye(data.stations, Setup::kEyeInHand, X0, {}, options);
  REQUIRE(plain.usable());
  CHECK(plain.outliers == 0);
  CHECK(RotationError(plain.X, data.X) > kLeastSquaresMinErrorRad);

  for (auto loss : {RefinementOptions::Loss::kHuber, RefinementOptions::Loss::kCauchy}) {
    options.loss = loss;
    const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, X0, {}, options);
    INFO((loss == RefinementOptions::Loss::kHuber ? "Huber: " : "Cauchy: ") << r.message);
    CHECK(r.status == RefinementResult::Status::kConverged);
    CHECK_THAT(r.X, IsometryNear(data.X, kRobustRotationTolRad, kRobustTranslationTolM));
    CHECK(r.outliers == 2);
    CHECK(r.final_cost < r.initial_cost);
  }
}

TEST_CASE("Refinement stops at max_iterations with a usable result", "[refinement]") {
  const SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 3);
  uint64_t state = 5;
  RefinementOptions options;
  options.max_iterations = 1;
  const RefinementResult r = RefineHandEye(
      data.stations, Setup::kEyeInHand, Perturb(data.X, 5.0 * kDeg, 0.05, &state), {}, options);
  CHECK(r.status == RefinementResult::Status::kMaxIterations);
  CHECK(r.usable());
  CHECK(r.iterations == 1);
  CHECK_THAT(r.message, Catch::Contains("max_iterations"));
  CHECK(r.final_cost < r.initial_cost);
}

TEST_CASE("Refinement fails with fewer than 3 stations", "[refinement]") {
  SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 1);
  data.stations.resize(2);
  const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, data.X, {}, {});
  CHECK(r.status == RefinementResult::Status::kFailed);
  CHECK_FALSE(r.usable());
  CHECK_THAT(r.message, Catch::Contains("at least 3 stations, got 2"));
}

TEST_CASE("Refinement fails on a non-finite station", "[refinement]") {
  SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 2);
  SECTION("camera pose") {
    data.stations[4].T_cam_ref.translation().x() = std::nan("");
    const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, data.X, {}, {});
    CHECK(r.status == RefinementResult::Status::kFailed);
    CHECK_THAT(r.message, Catch::Contains("station 4") && Catch::Contains("T_cam_ref"));
  }
  SECTION("robot pose") {
    data.stations[6].T_base_ee.linear()(1, 1) = std::numeric_limits<double>::infinity();
    const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, data.X, {}, {});
    CHECK(r.status == RefinementResult::Status::kFailed);
    CHECK_THAT(r.message, Catch::Contains("station 6") && Catch::Contains("T_base_ee"));
  }
  SECTION("seed") {
    Eigen::Isometry3d X0 = data.X;
    X0.translation().z() = std::nan("");
    const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, X0, {}, {});
    CHECK(r.status == RefinementResult::Status::kFailed);
    CHECK_THAT(r.message, Catch::Contains("X0"));
  }
}

TEST_CASE("Refinement fails when scales0 does not match the segments", "[refinement]") {
  FamilyOptions fo;
  fo.camera_unit_m = 0.1;
  const ScaledData scaled = SplitIntoSegments(MakeFamilyDataset(fo, 4), fo.camera_unit_m);
  const Eigen::Isometry3d X = MakeFamilyDataset(fo, 4).X;
  SECTION("count") {
    const RefinementResult r =
        RefineHandEye(scaled.stations, Setup::kEyeInHand, X, {0.1, 0.1}, {});
    CHECK(r.status == RefinementResult::Status::kFailed);
    CHECK_THAT(r.message, Catch::Contains("2 entries") && Catch::Contains("3 segments"));
  }
  SECTION("value") {
    const RefinementResult r =
        RefineHandEye(scaled.stations, Setup::kEyeInHand, X, {0.1, -0.1, 0.1}, {});
    CHECK(r.status == RefinementResult::Status::kFailed);
    CHECK_THAT(r.message, Catch::Contains("scales0[1]"));
  }
}

TEST_CASE("Refinement fails when the stations do not determine X", "[refinement]") {
  // Table 1: one rotation axis leaves t_X free along it; no rotation leaves t_X free.
  const MotionFamily family = GENERATE(MotionFamily::kSingleAxis, MotionFamily::kPureTranslation);
  FamilyOptions fo;
  fo.family = family;
  const SyntheticDataset data = MakeFamilyDataset(fo, 9);
  const RefinementResult r = RefineHandEye(data.stations, Setup::kEyeInHand, data.X, {}, {});
  CHECK(r.status == RefinementResult::Status::kFailed);
  CHECK_THAT(r.message, Catch::Contains("singular"));
}

TEST_CASE("RefinementOptions::Validate names the offending field", "[refinement]") {
  RefinementOptions o;
  CHECK_NOTHROW(o.Validate());
  SECTION("loss_scale") {
    o.loss_scale = 0.0;
    CHECK_THROWS_WITH(o.Validate(), Catch::Contains("refinement.loss_scale"));
  }
  SECTION("max_iterations") {
    o.max_iterations = 0;
    CHECK_THROWS_WITH(o.Validate(), Catch::Contains("refinement.max_iterations"));
  }
  SECTION("tolerance") {
    o.tolerance = std::nan("");
    CHECK_THROWS_WITH(o.Validate(), Catch::Contains("refinement.tolerance"));
  }
  SECTION("negative noise") {
    o.noise.robot_trans_m = -1.0;
    CHECK_THROWS_WITH(o.Validate(), Catch::Contains("refinement.noise.robot_trans_m"));
  }
  SECTION("no rotation noise at all") {
    o.noise.robot_rot_rad = 0.0;
    o.noise.camera_rot_rad = 0.0;
    CHECK_THROWS_WITH(o.Validate(), Catch::Contains("refinement.noise.camera_rot_rad"));
  }
  SECTION("every problem is reported at once") {
    o.loss_scale = -1.0;
    o.tolerance = -1.0;
    CHECK_THROWS_WITH(o.Validate(), Catch::Contains("loss_scale") && Catch::Contains("tolerance"));
  }
  SECTION("RefineHandEye validates its options") {
    o.loss_scale = -1.0;
    const SyntheticDataset data = MakeProtocolDataset(ProtocolOptions{}, 1);
    CHECK_THROWS_AS(RefineHandEye(data.stations, Setup::kEyeInHand, data.X, {}, o),
                    std::invalid_argument);
  }
}

}  // namespace
}  // namespace handeye::core
