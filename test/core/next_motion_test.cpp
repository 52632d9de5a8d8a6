#include "handeye/core/next_motion.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>
#include <Eigen/Eigenvalues>

#include "handeye/core/calibration.h"
#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::core {
namespace {

using test::IsMatrixNear;
using test::RotationError;
using test::TranslationError;

constexpr double kDeg = M_PI / 180.0;

// Adjoint of T in [omega; v] ordering: T Exp(d) T^-1 = Exp(Ad_T d).
Matrix6d Adjoint(const Eigen::Isometry3d& T) {
  Matrix6d ad = Matrix6d::Zero();
  ad.topLeftCorner<3, 3>() = T.linear();
  ad.bottomLeftCorner<3, 3>() = Hat(T.translation()) * T.linear();
  ad.bottomRightCorner<3, 3>() = T.linear();
  return ad;
}

std::vector<int> AllIndices(size_t n) {
  std::vector<int> out;
  for (size_t i = 0; i < n; ++i) out.push_back(static_cast<int>(i));
  return out;
}

// RMS |t_cam_ref| over the used stations (metric data).
double CameraDistance(const std::vector<Station>& stations, const std::vector<int>& used) {
  double sum = 0.0;
  for (int i : used) sum += stations[static_cast<size_t>(i)].T_cam_ref.translation().squaredNorm();
  return std::sqrt(sum / static_cast<double>(used.size()));
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Uniform on the unit sphere: z uniform in [-1, 1], azimuth uniform (Archimedes).
Eigen::Vector3d RandomUnit(uint64_t* state) {
  const double z = 2.0 * Uniform01(state) - 1.0;
  const double phi = 2.0 * M_PI * Uniform01(state);
  const double r = std::sqrt(1.0 - z * z);
  return Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z);
}

// Noise as the synthetic generator adds it: Gaussian on the Rodrigues vector and on the
// translation.
Eigen::Isometry3d Noisy(const Eigen::Isometry3d& T, uint64_t* state, double rot_sigma,
                        double trans_sigma) {
  const Eigen::Vector3d dw(StandardNormal(state), StandardNormal(state), StandardNormal(state));
  const Eigen::Vector3d dt(StandardNormal(state), StandardNormal(state), StandardNormal(state));
  return MakeIsometry(LogSO3(T.linear()) + rot_sigma * dw, T.translation() + trans_sigma * dt);
}

TEST_CASE("the pair residual's Jacobian wrt X Exp(d) is Ad_B - I, and two stations leave its "
          "kernel unseen",
          "[next_motion]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const uint64_t seed = GENERATE(1, 2, 3);
  ProtocolOptions po;
  po.stations = 2;
  po.setup = setup;
  const SyntheticDataset data = MakeProtocolDataset(po, seed);
  const MotionPair pair = MakePair(setup, data.truth[0], data.truth[1]);
  // The residual of X^-1 A X B^-1 at X Exp(d), X perturbed as (R Exp(w), t + R v).
  auto residual = [&](const Vector6d& d) {
    const Eigen::Isometry3d Xd = data.X * MakeIsometry(d.head<3>(), d.tail<3>());
    const Eigen::Isometry3d E = Xd.inverse() * pair.A * Xd * pair.B.inverse();
    Vector6d r;
    r << LogSO3(E.linear()), E.translation();
    return r;
  };
  CHECK(residual(Vector6d::Zero()).norm() <= 1e-12);
  constexpr double kStep = 1e-6;
  Matrix6d numeric;
  for (int k = 0; k < 6; ++k) {
    const Vector6d h = kStep * Vector6d::Unit(k);
    numeric.col(k) = (residual(h) - residual(-h)) / (2.0 * kStep);
  }
  const Matrix6d J = Adjoint(pair.B) - Matrix6d::Identity();
  CHECK_THAT(numeric, IsMatrixNear(J, 1e-6));

  // The information of the two stations vanishes exactly on the kernel of J (rotation about
  // and translation along B's screw axis) and nowhere else.
  const Matrix6d info = HandEyeInformation(data.truth, {0, 1}, setup, data.X, PoseNoise{});
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(info);
  const Eigen::Matrix<double, 6, 2> kernel = eig.eigenvectors().leftCols<2>();
  INFO("eigenvalues " << eig.eigenvalues().transpose());
  CHECK((J * kernel).norm() <= 1e-6 * J.norm());
  CHECK(eig.eigenvalues()(1) <= 1e-9 * eig.eigenvalues()(5));
  CHECK(eig.eigenvalues()(2) >= 1e-6 * eig.eigenvalues()(5));
}

TEST_CASE("OrbitHandPose turns the end effector about axis_ee through the target centre",
          "[next_motion]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  ProtocolOptions po;
  po.stations = 3;
  po.setup = setup;
  const SyntheticDataset data = MakeProtocolDataset(po, 7);
  uint64_t state = 99;
  for (const Station& from : data.truth) {
    const Eigen::Vector3d axis = RandomUnit(&state);
    const double angle = 25.0 * kDeg;
    const Eigen::Isometry3d T_base_ee = OrbitHandPose(from, setup, data.X, axis, angle);
    const Eigen::Isometry3d motion = from.T_base_ee.inverse() * T_base_ee;
    CHECK_THAT(Eigen::Matrix3d(motion.linear()), IsMatrixNear(ExpSO3(angle * axis), 1e-12));
    // The camera pose the chain predicts: the target centre keeps its camera coordinates.
    const Eigen::Isometry3d T_cam_ref =
        data.X.inverse() * HandPose(setup, T_base_ee).inverse() * data.Z;
    CHECK_THAT(Eigen::Vector3d(T_cam_ref.translation()),
               IsMatrixNear(Eigen::Vector3d(from.T_cam_ref.translation()), 1e-9));
    CHECK(RotationError(T_cam_ref, from.T_cam_ref) == Approx(angle).epsilon(1e-9));
  }
}

TEST_CASE("the predicted worst ratio is the one of the calibration's published covariance",
          "[next_motion]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const uint64_t seed = GENERATE(range(1, 6));
  ProtocolOptions po;
  po.stations = 12;
  po.setup = setup;
  const SyntheticDataset data = MakeProtocolDataset(po, seed);
  const Calibration cal = CalibrateStations(data.stations, setup, CalibrationOptions{});
  REQUIRE(cal.solution.status == HandEyeSolution::Status::kFull);
  const StatusBounds bounds;
  const double published = WorstStdRatio(cal.solution.covariance, bounds,
                                         CameraDistance(data.stations, cal.used));
  const MotionAdvice advice = AdviseNextMotion(data.stations, cal.used, setup, cal.solution.X,
                                               cal.noise, bounds, MotionAdviceOptions{});
  INFO("published " << published << ", predicted " << advice.worst_ratio_now);
  CHECK(advice.worst_ratio_now == Approx(published).epsilon(0.15));
  CHECK(advice.worst_ratio_after <= advice.worst_ratio_now);
}

TEST_CASE("planar motions: the advice turns about an axis far from the common one",
          "[next_motion]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const uint64_t seed = GENERATE(range(1, 6));
  FamilyOptions fo;
  fo.family = MotionFamily::kSingleAxis;
  fo.setup = setup;
  fo.stations = 6;
  fo.axis = Eigen::Vector3d(0.3, -0.5, 1.0).normalized();
  fo.rot_noise_rad = 0.001;
  fo.trans_noise_m = 0.001;
  const SyntheticDataset data = MakeFamilyDataset(fo, seed);
  // The common axis in the end-effector frame (the same for every station).
  const Eigen::Vector3d common =
      LogSO3(data.truth[0].T_base_ee.linear().transpose() * data.truth[1].T_base_ee.linear())
          .normalized();
  PoseNoise noise;
  noise.robot_rot_rad = noise.camera_rot_rad = fo.rot_noise_rad;
  noise.robot_trans_m = noise.camera_trans_m = fo.trans_noise_m;
  const MotionAdvice advice =
      AdviseNextMotion(data.stations, AllIndices(data.stations.size()), setup, data.X, noise,
                       StatusBounds{}, MotionAdviceOptions{});
  const double angle_deg = std::acos(std::min(1.0, std::abs(advice.axis_ee.dot(common)))) / kDeg;
  INFO("axis " << advice.axis_ee.transpose() << " at " << angle_deg << " deg from the common "
               << common.transpose() << "; ratio " << advice.worst_ratio_now << " -> "
               << advice.worst_ratio_after);
  REQUIRE(advice.useful);
  CHECK(advice.axis_ee.norm() == Approx(1.0));
  CHECK(angle_deg > 60.0);
  CHECK(advice.worst_ratio_after < 0.5 * advice.worst_ratio_now);
}

TEST_CASE("no used station, or nothing left to gain, is not useful", "[next_motion]") {
  ProtocolOptions po;
  po.stations = 200;
  const SyntheticDataset data = MakeProtocolDataset(po, 3);
  const MotionAdvice none = AdviseNextMotion(data.stations, {}, po.setup, data.X, PoseNoise{},
                                             StatusBounds{}, MotionAdviceOptions{});
  CHECK_FALSE(none.useful);
  CHECK(none.axis_ee == Eigen::Vector3d::Zero());
  // One more station among 200, barely moved from the newest, adds about 1 / 200 of the
  // information: far less than the 1 % the advice asks for.
  MotionAdviceOptions tiny;
  tiny.max_angle_rad = 1e-3;
  const MotionAdvice advice =
      AdviseNextMotion(data.stations, AllIndices(data.stations.size()), po.setup, data.X,
                       PoseNoise{}, StatusBounds{}, tiny);
  INFO("ratio " << advice.worst_ratio_now << " -> " << advice.worst_ratio_after);
  CHECK_FALSE(advice.useful);
  CHECK(advice.axis_ee == Eigen::Vector3d::Zero());
  CHECK(advice.angle_rad == 0.0);
  CHECK(advice.worst_ratio_after <= advice.worst_ratio_now);
  CHECK(advice.worst_ratio_after >= 0.99 * advice.worst_ratio_now);
  // The same stations with room to move: still a gain, but a small one.
  const MotionAdvice roomy =
      AdviseNextMotion(data.stations, AllIndices(data.stations.size()), po.setup, data.X,
                       PoseNoise{}, StatusBounds{}, MotionAdviceOptions{});
  INFO("with 30 deg: " << roomy.worst_ratio_now << " -> " << roomy.worst_ratio_after);
  CHECK(roomy.worst_ratio_after <= advice.worst_ratio_after);
}

TEST_CASE("invalid options and inputs are refused", "[next_motion]") {
  ProtocolOptions po;
  po.stations = 4;
  const SyntheticDataset data = MakeProtocolDataset(po, 5);
  const std::vector<int> used = AllIndices(data.stations.size());
  auto advise = [&](const std::vector<Station>& stations, const Eigen::Isometry3d& X,
                    const PoseNoise& noise, const MotionAdviceOptions& options) {
    return AdviseNextMotion(stations, used, po.setup, X, noise, StatusBounds{}, options);
  };
  auto refuses = [&](const MotionAdviceOptions& options, const char* field) {
    try {
      options.Validate();
      FAIL("accepted an invalid " << field);
    } catch (const std::invalid_argument& e) {
      CHECK_THAT(e.what(), Catch::Contains(field));
    }
    CHECK_THROWS_AS(advise(data.stations, data.X, PoseNoise{}, options), std::invalid_argument);
  };
  MotionAdviceOptions o;
  o.max_angle_rad = 0.0;
  refuses(o, "max_angle_rad");
  o = {};
  o.angle_fractions = {};
  refuses(o, "angle_fractions");
  o = {};
  o.angle_fractions = {0.5, 1.5};
  refuses(o, "angle_fractions[1]");
  o = {};
  o.axes = 1;
  refuses(o, "axes");
  o = {};
  o.good_enough = 0.0;
  refuses(o, "good_enough");

  std::vector<Station> bad = data.stations;
  bad[2].T_cam_ref.translation().x() = std::nan("");
  CHECK_THROWS_WITH(advise(bad, data.X, PoseNoise{}, {}), Catch::Contains("station 2"));
  CHECK_THROWS_WITH(HandEyeInformation(bad, used, po.setup, data.X, PoseNoise{}),
                    Catch::Contains("T_cam_ref"));
  Eigen::Isometry3d X = data.X;
  X.linear() *= 2.0;
  CHECK_THROWS_WITH(advise(data.stations, X, PoseNoise{}, {}), Catch::Contains("X is not"));
  PoseNoise noise;
  noise.robot_rot_rad = -1.0;
  CHECK_THROWS_WITH(advise(data.stations, data.X, noise, {}), Catch::Contains("robot_rot_rad"));
}

// One calibration run that adds stations by a motion rule; the truth makes the new poses.
struct Run {
  std::vector<Station> stations;
  std::vector<Station> truth;
  Calibration cal;

  void Calibrate(Setup setup) { cal = CalibrateStations(stations, setup, CalibrationOptions{}); }

  // Moves from the newest used station by (axis_ee, angle), computed with the estimate the
  // way a robot would be commanded, then measures the new station with the generator's noise.
  void Add(const SyntheticDataset& data, const ProtocolOptions& po, const Eigen::Vector3d& axis_ee,
           double angle, uint64_t* state) {
    const size_t from = static_cast<size_t>(cal.used.back());
    const Eigen::Isometry3d commanded =
        OrbitHandPose(stations[from], data.setup, cal.solution.X, axis_ee, angle);
    const Eigen::Isometry3d motion = stations[from].T_base_ee.inverse() * commanded;
    Station t = truth[from];
    t.utime = truth.back().utime + 1000000;
    t.T_base_ee = truth[from].T_base_ee * motion;
    t.T_cam_ref = data.X.inverse() * HandPose(data.setup, t.T_base_ee).inverse() * data.Z;
    Station m = t;
    m.T_base_ee = Noisy(t.T_base_ee, state, po.robot_rot_noise_rad, po.robot_trans_noise_m);
    m.T_cam_ref = Noisy(t.T_cam_ref, state, po.camera_rot_noise_rad, po.camera_trans_noise_m);
    truth.push_back(t);
    stations.push_back(m);
  }

  double PredictedRatio() const {
    return WorstStdRatio(cal.solution.covariance, StatusBounds{}, CameraDistance(stations, cal.used));
  }
};

TEST_CASE("following the advice shrinks the predicted and the true error faster than random "
          "motions of the same size",
          "[next_motion]") {
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  // The medians of the true errors over n seeds scatter by about 0.5 / sqrt(n) of their value;
  // 100 seeds resolve the advice's gain (about 20 %) several times over.
  constexpr int kSeeds = 100;
  constexpr int kAdditions = 5;
  std::vector<double> ratio_advice, ratio_random, rot_advice, rot_random, trans_advice, trans_random;
  int not_useful = 0;
  int advice_predicted_lower = 0;
  for (uint64_t seed = 1; seed <= kSeeds; ++seed) {
    ProtocolOptions po;
    po.stations = 3;
    po.setup = setup;
    const SyntheticDataset data = MakeProtocolDataset(po, seed);
    Run advised{data.stations, data.truth, {}};
    Run random = advised;
    // Both runs draw the same measurement noise, so that they differ by their motions only.
    uint64_t advised_noise = 1000 + seed;
    uint64_t random_noise = advised_noise;
    uint64_t axis_state = 2000 + seed;
    for (int k = 0; k < kAdditions; ++k) {
      advised.Calibrate(setup);
      random.Calibrate(setup);
      const MotionAdvice advice =
          AdviseNextMotion(advised.stations, advised.cal.used, setup, advised.cal.solution.X,
                           advised.cal.noise, StatusBounds{}, MotionAdviceOptions{});
      const Eigen::Vector3d random_axis = RandomUnit(&axis_state);
      double angle = advice.angle_rad;
      Eigen::Vector3d axis = advice.axis_ee;
      if (!advice.useful) {
        ++not_useful;
        angle = MotionAdviceOptions{}.max_angle_rad;
        axis = random_axis;
      }
      advised.Add(data, po, axis, angle, &advised_noise);
      random.Add(data, po, random_axis, angle, &random_noise);
    }
    advised.Calibrate(setup);
    random.Calibrate(setup);
    ratio_advice.push_back(advised.PredictedRatio());
    ratio_random.push_back(random.PredictedRatio());
    if (ratio_advice.back() < ratio_random.back()) ++advice_predicted_lower;
    rot_advice.push_back(RotationError(advised.cal.solution.X, data.X));
    rot_random.push_back(RotationError(random.cal.solution.X, data.X));
    trans_advice.push_back(TranslationError(advised.cal.solution.X, data.X));
    trans_random.push_back(TranslationError(random.cal.solution.X, data.X));
  }
  INFO((setup == Setup::kEyeInHand ? "eye-in-hand" : "eye-to-hand")
       << " medians over " << kSeeds << " seeds after " << kAdditions
       << " additions, advice vs random: predicted worst ratio " << Median(ratio_advice) << " vs "
       << Median(ratio_random) << " (advice lower in " << advice_predicted_lower
       << " seeds), rotation error " << Median(rot_advice) / kDeg << " vs "
       << Median(rot_random) / kDeg << " deg, translation error " << Median(trans_advice) * 1e3
       << " vs " << Median(trans_random) * 1e3 << " mm; advice not useful " << not_useful
       << " times");
  CHECK(not_useful <= kSeeds * kAdditions / 20);
  CHECK(Median(ratio_advice) < 0.85 * Median(ratio_random));
  CHECK(advice_predicted_lower >= 3 * kSeeds / 4);
  CHECK(Median(rot_advice) < Median(rot_random));
  CHECK(Median(trans_advice) < Median(trans_random));
}

}  // namespace
}  // namespace handeye::core
