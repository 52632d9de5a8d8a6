#include "handeye/core/next_motion.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>

#include "handeye/core/error.h"

namespace handeye::core {

namespace {

using Matrix12d = Eigen::Matrix<double, 12, 12>;
using Matrix6x12d = Eigen::Matrix<double, 6, 12>;

// The prior's standard deviation per component, in units of the status bound: large enough
// to change no determined direction, small enough to make the information invertible.
constexpr double kPriorBounds = 1e3;

// A candidate must lower the worst ratio by more than this fraction to be worth making.
constexpr double kUsefulReduction = 0.01;

void RequireRigid(const Eigen::Isometry3d& T, const std::string& what) {
  if (!IsValidRigid(T)) throw std::invalid_argument(what + " is not a finite rigid transform");
}

void CheckInputs(const std::vector<Station>& stations, const std::vector<int>& used,
                 const Eigen::Isometry3d& X, const PoseNoise& noise) {
  for (int i : used) {
    HANDEYE_CHECK(i >= 0 && static_cast<size_t>(i) < stations.size(),
                  "used index " + std::to_string(i) + " out of range for " +
                      std::to_string(stations.size()) + " stations");
  }
  RequireRigid(X, "X");
  RefinementOptions as_refinement;
  as_refinement.noise = noise;
  try {
    as_refinement.Validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("noise is invalid: ") + e.what());
  }
  for (int i : used) {
    const Station& s = stations[static_cast<size_t>(i)];
    const std::string name = "station " + std::to_string(i) + " (utime " + std::to_string(s.utime) + "): ";
    RequireRigid(s.T_base_ee, name + "T_base_ee");
    RequireRigid(s.T_cam_ref, name + "T_cam_ref");
  }
}

// The chain's constant H X C of one station: T_base_ref (eye-in-hand) or T_ee_ref.
Eigen::Isometry3d ChainConstant(const Station& s, Setup setup, const Eigen::Isometry3d& X) {
  return HandPose(setup, s.T_base_ee) * X * s.T_cam_ref;
}

// The normal matrix over (d, z) of one station: F^T S^-1 F with F = [J_X J_Z]. Zero when the
// station covariance is not positive definite.
Matrix12d StationNormal(const Station& s, Setup setup, const Eigen::Isometry3d& X,
                        const Eigen::Isometry3d& Z, const PoseNoise& noise) {
  const StationResidual r = EvaluateStationResidual(s, setup, X, Z, 1.0, noise);
  const Eigen::LLT<Matrix6d> llt(r.covariance);
  if (llt.info() != Eigen::Success) return Matrix12d::Zero();
  Matrix6x12d F;
  F << r.J_X, r.J_Z;
  const Matrix6x12d W_F = llt.solve(F);
  return F.transpose() * W_F;
}

// The information on d: the Schur complement of the z block of N.
Matrix6d EliminateZ(const Matrix12d& N) {
  const Eigen::LDLT<Matrix6d> zz(N.bottomRightCorner<6, 6>());
  const Matrix6d dz = N.topRightCorner<6, 6>();
  Matrix6d info = N.topLeftCorner<6, 6>() - dz * zz.solve(dz.transpose());
  return 0.5 * (info + info.transpose());
}

struct Accumulated {
  Matrix12d N = Matrix12d::Zero();
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
  double sum_squared_distance = 0.0;  // sum of |t_cam_ref|^2
};

// Over the used stations of the newest used station's segment: each segment has its own
// reference frame, and the next motion extends the newest.
Accumulated Accumulate(const std::vector<Station>& stations, const std::vector<int>& all_used,
                       Setup setup, const Eigen::Isometry3d& X, const PoseNoise& noise) {
  Accumulated acc;
  if (all_used.empty()) return acc;
  std::vector<int> used;
  const int segment = stations[static_cast<size_t>(all_used.back())].segment;
  for (int i : all_used) {
    if (stations[static_cast<size_t>(i)].segment == segment) used.push_back(i);
  }
  Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  for (int i : used) {
    const Station& s = stations[static_cast<size_t>(i)];
    const Eigen::Isometry3d Z_i = ChainConstant(s, setup, X);
    R_sum += Z_i.linear();
    t_sum += Z_i.translation();
    acc.sum_squared_distance += s.T_cam_ref.translation().squaredNorm();
  }
  acc.Z.linear() = ProjectToSO3(R_sum);
  acc.Z.translation() = t_sum / static_cast<double>(used.size());
  for (int i : used) acc.N += StationNormal(stations[static_cast<size_t>(i)], setup, X, acc.Z, noise);
  return acc;
}

// Covariance from N with the prior added to the information on d.
Matrix6d Covariance(const Matrix12d& N, const Matrix6d& prior) {
  const Matrix6d info = EliminateZ(N) + prior;
  return info.ldlt().solve(Matrix6d::Identity());
}

// Points of a Fibonacci lattice on the unit sphere.
std::vector<Eigen::Vector3d> FibonacciSphere(int n) {
  const double golden_angle = M_PI * (3.0 - std::sqrt(5.0));
  std::vector<Eigen::Vector3d> points;
  points.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden_angle * i;
    points.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
  }
  return points;
}

}  // namespace

void MotionAdviceOptions::Validate() const {
  auto fail = [](const std::string& field, const std::string& rule, double value) {
    std::ostringstream os;
    os << "motion_advice." << field << " " << rule << ", got " << value;
    throw std::invalid_argument(os.str());
  };
  if (!(std::isfinite(max_angle_rad) && max_angle_rad > 0.0 && max_angle_rad <= M_PI)) {
    fail("max_angle_rad", "must be in (0, pi]", max_angle_rad);
  }
  if (angle_fractions.empty()) fail("angle_fractions", "must not be empty, size", 0.0);
  for (size_t k = 0; k < angle_fractions.size(); ++k) {
    const double f = angle_fractions[k];
    if (!(f > 0.0 && f <= 1.0)) fail("angle_fractions[" + std::to_string(k) + "]", "must be in (0, 1]", f);
  }
  if (axes < 2) fail("axes", "must be >= 2", axes);
  if (!(good_enough > 0.0 && good_enough <= 1.0)) fail("good_enough", "must be in (0, 1]", good_enough);
}

double WorstStdRatio(const Matrix6d& covariance, const StatusBounds& bounds,
                     double camera_distance) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  auto block_std = [](const Eigen::Matrix3d& block) {
    const double trace = block.trace();
    return block.allFinite() && trace >= 0.0 ? std::sqrt(trace) : kInf;
  };
  const double rot = block_std(covariance.topLeftCorner<3, 3>()) / bounds.max_rotation_std_rad;
  const double trans_bound = bounds.max_translation_std_fraction * camera_distance;
  const double trans = std::isfinite(trans_bound) && trans_bound > 0.0
                           ? block_std(covariance.bottomRightCorner<3, 3>()) / trans_bound
                           : kInf;
  return std::max(rot, trans);
}

Matrix6d HandEyeInformation(const std::vector<Station>& stations, const std::vector<int>& used,
                            Setup setup, const Eigen::Isometry3d& X, const PoseNoise& noise) {
  CheckInputs(stations, used, X, noise);
  if (used.empty()) return Matrix6d::Zero();
  return EliminateZ(Accumulate(stations, used, setup, X, noise).N);
}

Eigen::Isometry3d OrbitHandPose(const Station& from, Setup setup, const Eigen::Isometry3d& X,
                                const Eigen::Vector3d& axis_ee, double angle_rad) {
  const Eigen::Vector3d p_base_or_cam = X * from.T_cam_ref.translation();
  // Eye-in-hand: X p is already in the end-effector frame; eye-to-hand it is in the base frame.
  const Eigen::Vector3d q = setup == Setup::kEyeInHand ? p_base_or_cam
                                                       : from.T_base_ee.inverse() * p_base_or_cam;
  const Eigen::Matrix3d R = ExpSO3(angle_rad * axis_ee.normalized());
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  M.linear() = R;
  M.translation() = q - R * q;
  return from.T_base_ee * M;
}

MotionAdvice AdviseNextMotion(const std::vector<Station>& stations, const std::vector<int>& used,
                              Setup setup, const Eigen::Isometry3d& X, const PoseNoise& noise,
                              const StatusBounds& bounds, const MotionAdviceOptions& options) {
  options.Validate();
  bounds.Validate();
  CheckInputs(stations, used, X, noise);
  MotionAdvice advice;
  advice.worst_ratio_now = std::numeric_limits<double>::infinity();
  advice.worst_ratio_after = advice.worst_ratio_now;
  if (used.empty()) return advice;

  const Accumulated acc = Accumulate(stations, used, setup, X, noise);
  const double n = static_cast<double>(used.size());
  const double distance = std::sqrt(acc.sum_squared_distance / n);
  if (!(std::isfinite(distance) && distance > 0.0)) return advice;
  const double rot_prior = kPriorBounds * bounds.max_rotation_std_rad;
  const double trans_prior = kPriorBounds * bounds.max_translation_std_fraction * distance;
  Vector6d prior_diagonal;
  prior_diagonal << Eigen::Vector3d::Constant(1.0 / (rot_prior * rot_prior)),
      Eigen::Vector3d::Constant(1.0 / (trans_prior * trans_prior));
  const Matrix6d prior = prior_diagonal.asDiagonal();
  advice.worst_ratio_now = WorstStdRatio(Covariance(acc.N, prior), bounds, distance);
  if (!std::isfinite(advice.worst_ratio_now)) return advice;

  const Station& from = stations[static_cast<size_t>(used.back())];
  const Eigen::Isometry3d HXC = ChainConstant(from, setup, X);
  const Eigen::Isometry3d X_inv = X.inverse();
  const std::vector<Eigen::Vector3d> axes = FibonacciSphere(options.axes);
  std::vector<double> angles;
  for (double f : options.angle_fractions) angles.push_back(f * options.max_angle_rad);
  std::sort(angles.begin(), angles.end());

  // The best axis of every angle, in ascending angle order.
  struct Best {
    double ratio = std::numeric_limits<double>::infinity();
    size_t axis = 0;
  };
  std::vector<Best> best(angles.size());
  for (size_t k = 0; k < angles.size(); ++k) {
    for (size_t a = 0; a < axes.size(); ++a) {
      Station candidate = from;
      candidate.T_base_ee = OrbitHandPose(from, setup, X, axes[a], angles[k]);
      candidate.T_cam_ref = X_inv * HandPose(setup, candidate.T_base_ee).inverse() * HXC;
      const Matrix12d N = acc.N + StationNormal(candidate, setup, X, acc.Z, noise);
      const double distance_after = std::sqrt(
          (acc.sum_squared_distance + candidate.T_cam_ref.translation().squaredNorm()) / (n + 1.0));
      const double ratio = WorstStdRatio(Covariance(N, prior), bounds, distance_after);
      if (ratio < best[k].ratio) best[k] = {ratio, a};
    }
  }
  double best_ratio = best.front().ratio;
  for (const Best& b : best) best_ratio = std::min(best_ratio, b.ratio);
  advice.worst_ratio_after = best_ratio;
  const double best_reduction = advice.worst_ratio_now - best_ratio;
  if (!(best_reduction > kUsefulReduction * advice.worst_ratio_now)) return advice;
  for (size_t k = 0; k < angles.size(); ++k) {
    if (advice.worst_ratio_now - best[k].ratio >= options.good_enough * best_reduction) {
      advice.useful = true;
      advice.axis_ee = axes[best[k].axis];
      advice.angle_rad = angles[k];
      advice.worst_ratio_after = best[k].ratio;
      break;
    }
  }
  return advice;
}

}  // namespace handeye::core
