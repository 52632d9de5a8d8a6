#pragma once

#include <cmath>
#include <sstream>
#include <string>

#include <catch2/catch.hpp>
#include <Eigen/Geometry>

#include "handeye/core/error.h"
#include "handeye/core/lie.h"

namespace handeye::test {

/// Rotation angle (rad) and translation distance (m) between two rigid transforms.
inline double RotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return core::RotationAngle(a.linear().transpose() * b.linear());
}
inline double TranslationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

/// Matches a rigid transform within a rotation tolerance (rad) and a translation tolerance (m);
/// on failure prints expected, actual and both differences.
class IsometryNear : public Catch::MatcherBase<Eigen::Isometry3d> {
 public:
  IsometryNear(const Eigen::Isometry3d& expected, double rot_tol_rad, double trans_tol_m)
      : expected_(expected), rot_tol_(rot_tol_rad), trans_tol_(trans_tol_m) {}

  bool match(const Eigen::Isometry3d& actual) const override {
    actual_ = actual;
    return actual.matrix().allFinite() && RotationError(actual, expected_) <= rot_tol_ &&
           TranslationError(actual, expected_) <= trans_tol_;
  }

  std::string describe() const override {
    std::ostringstream os;
    os.precision(12);
    os << "\nis near (rot tol " << rot_tol_ << " rad, trans tol " << trans_tol_ << " m)\n"
       << expected_.matrix() << "\nactual\n"
       << actual_.matrix() << "\nrotation error " << RotationError(actual_, expected_)
       << " rad, translation error " << TranslationError(actual_, expected_) << " m";
    return os.str();
  }

 private:
  Eigen::Isometry3d expected_;
  double rot_tol_;
  double trans_tol_;
  mutable Eigen::Isometry3d actual_ = Eigen::Isometry3d::Identity();
};

/// Matches any Eigen matrix within an absolute tolerance on the largest coefficient difference.
template <typename M>
class MatrixNear : public Catch::MatcherBase<M> {
 public:
  MatrixNear(const M& expected, double tol) : expected_(expected), tol_(tol) {}
  bool match(const M& actual) const override {
    actual_ = actual;
    return actual.allFinite() && (actual - expected_).cwiseAbs().maxCoeff() <= tol_;
  }
  std::string describe() const override {
    std::ostringstream os;
    os.precision(15);
    os << "\nis within " << tol_ << " of\n"
       << expected_ << "\nactual\n"
       << actual_ << "\nmax difference " << (actual_ - expected_).cwiseAbs().maxCoeff();
    return os.str();
  }

 private:
  M expected_;
  double tol_;
  mutable M actual_;
};

template <typename M>
MatrixNear<M> IsMatrixNear(const M& expected, double tol) {
  return MatrixNear<M>(expected, tol);
}

/// Matches a handeye::Error of the given kind (for CHECK_THROWS_MATCHES(expr, Error, ...)); on
/// failure prints the expected kind, the actual one and the message.
class HasErrorKind : public Catch::MatcherBase<Error> {
 public:
  explicit HasErrorKind(ErrorKind expected) : expected_(expected) {}

  bool match(const Error& actual) const override {
    actual_kind_ = actual.kind();
    actual_message_ = actual.what();
    return actual.kind() == expected_;
  }

  std::string describe() const override {
    return std::string("has kind '") + ToString(expected_) + "'; actual kind '" +
           ToString(actual_kind_) + "', message: " + actual_message_;
  }

 private:
  ErrorKind expected_;
  mutable ErrorKind actual_kind_ = ErrorKind::kBadInput;
  mutable std::string actual_message_;
};

}  // namespace handeye::test
