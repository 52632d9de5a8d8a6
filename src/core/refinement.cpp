#include "handeye/core/refinement.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace handeye::core {

namespace {

// Parameter layout of the normal equations: [omega_X, v_X, (omega_Z, v_Z) per reference
// frame, scales...]. One reference frame Z in metric mode; in unknown-scale mode one per
// segment (each reconstruction segment has its own world), in the scales' order.
struct Layout {
  int num_z = 1;
  int num_scales = 0;
  int Dim() const { return 6 + 6 * num_z + num_scales; }
  int ZOffset(int z) const { return 6 + 6 * z; }
  int ScaleOffset(int k) const { return 6 + 6 * num_z + k; }
};

// A station's Jacobian columns: X, its Z, its scale (a zero column in metric mode).
constexpr int kStationParams = 13;
using Matrix6x13d = Eigen::Matrix<double, 6, kStationParams>;
using Matrix13d = Eigen::Matrix<double, kStationParams, kStationParams>;
using Vector13d = Eigen::Matrix<double, kStationParams, 1>;
// Products of these small fixed-size blocks are written lazyProduct: beyond 20 in rows +
// columns + depth Eigen otherwise takes its blocked matrix-product path, whose set-up costs
// more than the product at this size (the per-station loops are the refinement's hot path).

// Jacobi-scaled normal matrices whose smallest eigenvalue is below this are rank deficient:
// an unobservable direction leaves only rounding there (~1e-16), while weakly excited but
// real directions of noisy data stay orders of magnitude above.
constexpr double kRankTol = 1e-12;

// Levenberg-Marquardt damping: initial value, relative to the diagonal of the normal matrix,
// and the value beyond which no step can make progress.
constexpr double kInitialDamping = 1e-4;
constexpr double kMaxDamping = 1e16;

// A station whose robust weight falls below this is counted as an outlier.
constexpr double kOutlierWeight = 0.5;

// What does not change between iterations.
struct StationData {
  Eigen::Matrix3d R_H;  // hand pose H = HandPose(setup, T_base_ee)
  Eigen::Vector3d t_H;
  Eigen::Matrix3d R_m;  // measured T_cam_ref; translation in camera units
  Eigen::Vector3d t_m;
  // Perturbation of H, (R_H Exp(h), t_H + h_t), per perturbation of the measured T_base_ee.
  Matrix6d J_H_robot;
  int scale_index = -1;  // -1 in metric mode
  int z_index = 0;       // its reference frame: its scale's segment, or 0 in metric mode
  // Station::camera_covariance, when the camera term follows it (see CovarianceParts).
  bool shaped = false;
  Matrix6d camera_shape = Matrix6d::Zero();
};

StationData MakeStationData(const Station& station, Setup setup, bool shaped) {
  StationData d;
  d.shaped = shaped;
  if (shaped) d.camera_shape = station.camera_covariance;
  const Eigen::Isometry3d H = HandPose(setup, station.T_base_ee);
  d.R_H = H.linear();
  d.t_H = H.translation();
  d.R_m = station.T_cam_ref.linear();
  d.t_m = station.T_cam_ref.translation();
  d.J_H_robot.setIdentity();
  if (setup == Setup::kEyeToHand) {
    // H = B^-1 with B = T_base_ee perturbed as (R_B Exp(m), t_B + m_t):
    // R_H' = R_H Exp(-R_B m) and t_H' = t_H + [t_H]x m - R_H m_t to first order.
    const Eigen::Matrix3d R_B = station.T_base_ee.linear();
    d.J_H_robot.block<3, 3>(0, 0) = -R_B;
    d.J_H_robot.block<3, 3>(3, 0) = Hat(d.t_H);
    d.J_H_robot.block<3, 3>(3, 3) = -d.R_H;
  }
  return d;
}

// The predicted camera pose C = X^-1 H^-1 Z and the residual against the measurement.
struct Prediction {
  Eigen::Matrix3d R_C;
  Eigen::Vector3d t_C;
  Eigen::Vector3d u;  // R_H^T (t_Z - t_H): the ref origin seen from the hand, hand frame
  Vector6d r;
};

void Predict(const StationData& d, const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z,
             double scale, Prediction* p) {
  const Eigen::Matrix3d R_Xt_R_Ht = X.linear().transpose() * d.R_H.transpose();
  p->u = d.R_H.transpose() * (Z.translation() - d.t_H);
  p->R_C = R_Xt_R_Ht * Z.linear();
  p->t_C = X.linear().transpose() * (p->u - X.translation());
  p->r.head<3>() = LogSO3(p->R_C.transpose() * d.R_m);
  p->r.tail<3>() = scale * d.t_m - p->t_C;
}

// Noise variances: rotation in rad^2, translation in squared length units. The order is that
// of the covariance parts (CovarianceParts). With the stations' camera shapes the camera term
// is one component, the image-noise variance in px^2, and the fourth is held at zero.
constexpr int kNoiseComponents = 4;
using NoiseVariances = std::array<double, kNoiseComponents>;  // robot rot, robot trans, camera rot, camera trans

NoiseVariances Variances(const PoseNoise& n, bool shaped) {
  if (shaped) {
    return {n.robot_rot_rad * n.robot_rot_rad, n.robot_trans_m * n.robot_trans_m,
            n.camera_pixel_sigma * n.camera_pixel_sigma, 0.0};
  }
  return {n.robot_rot_rad * n.robot_rot_rad, n.robot_trans_m * n.robot_trans_m,
          n.camera_rot_rad * n.camera_rot_rad, n.camera_trans_m * n.camera_trans_m};
}

// The camera rotation (rad^2) and translation (squared length, each station's through its
// scale) variance per axis per unit image-noise variance, averaged over the stations' shapes.
struct ShapeMeans {
  double rotation = 0.0;
  double translation = 0.0;
};

ShapeMeans MeanCameraShape(const std::vector<StationData>& data, const std::vector<double>& scales) {
  ShapeMeans m;
  for (const StationData& d : data) {
    const double scale = d.scale_index < 0 ? 1.0 : scales[static_cast<size_t>(d.scale_index)];
    m.rotation += d.camera_shape.topLeftCorner<3, 3>().trace() / 3.0;
    m.translation += scale * scale * d.camera_shape.bottomRightCorner<3, 3>().trace() / 3.0;
  }
  const double count = static_cast<double>(std::max<size_t>(data.size(), 1));
  m.rotation /= count;
  m.translation /= count;
  return m;
}

// The sigmas of the variances. With shapes, the camera's rotation and translation sigmas are
// the RMS per axis over the stations (MeanCameraShape).
PoseNoise Sigmas(const NoiseVariances& v, const std::vector<StationData>& data,
                 const std::vector<double>& scales) {
  PoseNoise n;
  n.robot_rot_rad = std::sqrt(v[0]);
  n.robot_trans_m = std::sqrt(v[1]);
  if (data.empty() || !data.front().shaped) {
    n.camera_rot_rad = std::sqrt(v[2]);
    n.camera_trans_m = std::sqrt(v[3]);
    n.camera_pixel_sigma = 0.0;
    return n;
  }
  const ShapeMeans m = MeanCameraShape(data, scales);
  n.camera_pixel_sigma = std::sqrt(v[2]);
  n.camera_rot_rad = std::sqrt(v[2] * m.rotation);
  n.camera_trans_m = std::sqrt(v[2] * m.translation);
  return n;
}

// The residual covariance is linear in the four noise variances: S = sum_k var_k P_k, with
// P_k the contribution of unit noise in component k. Isotropic noise per block makes each
// P_k a Gram product; the camera translation sigma in camera units is camera_trans_m / scale,
// which the residual's factor scale turns back into plain camera_trans. With the station's
// camera shape (camera_shape, per px^2) the camera part is J_camera shape J_camera^T, whose
// rotation and translation blocks and their correlation come from the detector, and the
// fourth part is zero.
using CovarianceParts = std::array<Matrix6d, kNoiseComponents>;

void StationCovarianceParts(const StationResidual& sr, const Matrix6d* camera_shape,
                            CovarianceParts* parts) {
  const Eigen::Matrix<double, 6, 3> J_rob_rot = sr.J_robot.leftCols<3>();
  const Eigen::Matrix<double, 6, 3> J_rob_trans = sr.J_robot.rightCols<3>();
  (*parts)[0].noalias() = J_rob_rot * J_rob_rot.transpose();
  (*parts)[1].noalias() = J_rob_trans * J_rob_trans.transpose();
  (*parts)[3].setZero();
  if (camera_shape != nullptr) {
    const Matrix6d JS = sr.J_camera.lazyProduct(*camera_shape);
    (*parts)[2].noalias() = JS.lazyProduct(sr.J_camera.transpose());
    return;
  }
  const Eigen::Matrix3d Jri = sr.J_camera.topLeftCorner<3, 3>();
  (*parts)[2].setZero();
  (*parts)[2].topLeftCorner<3, 3>().noalias() = Jri * Jri.transpose();
  (*parts)[3].bottomRightCorner<3, 3>().setIdentity();
}

Matrix6d Combine(const CovarianceParts& parts, const NoiseVariances& var) {
  Matrix6d S = Matrix6d::Zero();
  for (int k = 0; k < kNoiseComponents; ++k) S += var[static_cast<size_t>(k)] * parts[static_cast<size_t>(k)];
  return S;
}

// Inverse of a symmetric positive-definite 6x6 matrix through its Cholesky factor, written out
// for the fixed size: LLT::solve with a matrix right-hand side takes Eigen's blocked
// triangular-solve path, several times slower here. False when S is not positive definite.
bool InvertSpd(const Matrix6d& S, Matrix6d* inverse) {
  Matrix6d L = Matrix6d::Zero();
  for (int j = 0; j < 6; ++j) {
    double d = S(j, j);
    for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
    if (!(d > 0.0)) return false;
    L(j, j) = std::sqrt(d);
    for (int i = j + 1; i < 6; ++i) {
      double v = S(i, j);
      for (int k = 0; k < j; ++k) v -= L(i, k) * L(j, k);
      L(i, j) = v / L(j, j);
    }
  }
  Matrix6d L_inv = Matrix6d::Zero();  // lower triangular
  for (int j = 0; j < 6; ++j) {
    L_inv(j, j) = 1.0 / L(j, j);
    for (int i = j + 1; i < 6; ++i) {
      double v = 0.0;
      for (int k = j; k < i; ++k) v -= L(i, k) * L_inv(k, j);
      L_inv(i, j) = v / L(i, i);
    }
  }
  inverse->noalias() = L_inv.transpose() * L_inv;
  return inverse->allFinite();
}

// Residual, Jacobians and covariance at (X, Z, scale). Derivation, with E = R_C^T R_m,
// r_R = Log(E) and Jri = RightJacobianInverseSO3(r_R), using Log(E Exp(e)) ~ r_R + Jri e:
//   X -> (R_X Exp(a), t_X + R_X b): E -> E Exp(R_m^T a),   t_C -> t_C - b + [t_C]x a
//   Z -> (R_Z Exp(c), t_Z + R_Z d): E -> E Exp(-E^T c),    t_C -> t_C + R_C d
//   H -> (R_H Exp(h), t_H + h_t):   E -> E Exp(R_m^T R_X^T h),
//                                   t_C -> t_C + R_X^T [u]x h - R_X^T R_H^T h_t
//   C_meas -> (R_m Exp(n), t_m + n_t): E -> E Exp(n),      r_t -> r_t + scale n_t
//
// With var null only the residual and its Jacobians in X, Z and the scale are formed (the
// covariance and the Jacobians in the measurements are left as they were).
void LinearizeStation(const StationData& d, const Eigen::Isometry3d& X,
                      const Eigen::Isometry3d& Z, double scale, const NoiseVariances* var,
                      StationResidual* out) {
  Prediction p;
  Predict(d, X, Z, scale, &p);
  const Eigen::Matrix3d Jri = RightJacobianInverseSO3(p.r.head<3>());
  const Eigen::Matrix3d R_Xt = X.linear().transpose();
  out->residual = p.r;

  Matrix6d& J_X = out->J_X;
  J_X.block<3, 3>(0, 0) = Jri * d.R_m.transpose();
  J_X.block<3, 3>(0, 3).setZero();
  J_X.block<3, 3>(3, 0) = -Hat(p.t_C);
  J_X.block<3, 3>(3, 3).setIdentity();

  Matrix6d& J_Z = out->J_Z;
  J_Z.block<3, 3>(0, 0) = -Jri * (d.R_m.transpose() * p.R_C);
  J_Z.block<3, 3>(0, 3).setZero();
  J_Z.block<3, 3>(3, 0).setZero();
  J_Z.block<3, 3>(3, 3) = -p.R_C;

  out->J_scale.head<3>().setZero();
  out->J_scale.tail<3>() = d.t_m;
  if (var == nullptr) return;

  Matrix6d J_H;
  J_H.block<3, 3>(0, 0) = Jri * d.R_m.transpose() * R_Xt;
  J_H.block<3, 3>(0, 3).setZero();
  J_H.block<3, 3>(3, 0) = -R_Xt * Hat(p.u);
  J_H.block<3, 3>(3, 3) = R_Xt * d.R_H.transpose();
  out->J_robot.noalias() = J_H * d.J_H_robot;

  out->J_camera.setZero();
  out->J_camera.block<3, 3>(0, 0) = Jri;
  out->J_camera.block<3, 3>(3, 3) = scale * Eigen::Matrix3d::Identity();

  CovarianceParts parts;
  StationCovarianceParts(*out, d.shaped ? &d.camera_shape : nullptr, &parts);
  out->covariance = Combine(parts, *var);
}

// Robust loss rho(s) on the squared whitened norm s and its derivative (the IRLS weight).
// The threshold c = 6 loss_scale^2 puts loss_scale on the RMS component of the 6-vector.
struct Loss {
  RefinementOptions::Loss kind;
  double c;

  double Rho(double s) const {
    switch (kind) {
      case RefinementOptions::Loss::kNone: return s;
      case RefinementOptions::Loss::kHuber: return s <= c ? s : 2.0 * std::sqrt(c * s) - c;
      case RefinementOptions::Loss::kCauchy: return c * std::log1p(s / c);
    }
    return s;
  }
  double Weight(double s) const {
    switch (kind) {
      case RefinementOptions::Loss::kNone: return 1.0;
      case RefinementOptions::Loss::kHuber: return s <= c ? 1.0 : std::sqrt(c / s);
      case RefinementOptions::Loss::kCauchy: return 1.0 / (1.0 + s / c);
    }
    return 1.0;
  }
};

// The global indices of a station's 13 Jacobian columns (X, its Z, its scale), and how many
// of them are real (12 in metric mode).
int StationColumns(const Layout& layout, int z_index, int scale_index, std::array<int, kStationParams>* idx) {
  for (int k = 0; k < 6; ++k) (*idx)[static_cast<size_t>(k)] = k;
  for (int k = 0; k < 6; ++k) (*idx)[static_cast<size_t>(6 + k)] = layout.ZOffset(z_index) + k;
  if (scale_index < 0) return 12;
  (*idx)[12] = layout.ScaleOffset(scale_index);
  return kStationParams;
}

// The 6x13 Jacobian of a station's residual in its columns.
Matrix6x13d StationJacobian(const StationResidual& sr, bool scaled) {
  Matrix6x13d J;
  J.leftCols<6>() = sr.J_X;
  J.middleCols<6>(6) = sr.J_Z;
  J.col(12) = scaled ? sr.J_scale : Vector6d::Zero();
  return J;
}

// The refinement problem: station data, the current estimate and its linearisation, with
// every buffer sized once so that iterations do not allocate.
class Problem {
 public:
  Problem(std::vector<StationData> data, const Layout& layout, const RefinementOptions& options)
      : data_(std::move(data)),
        layout_(layout),
        dim_(layout.Dim()),
        var_(Variances(options.noise, Shaped())),
        loss_{options.loss, 6.0 * options.loss_scale * options.loss_scale},
        information_(data_.size()),
        weights_(data_.size()),
        squared_norms_(data_.size()),
        normal_(dim_, dim_),
        gradient_(dim_),
        damped_(dim_, dim_),
        step_(dim_),
        normal_step_(dim_),
        llt_(dim_) {}

  int Dim() const { return dim_; }
  const Layout& layout() const { return layout_; }
  // Whether the camera term follows the stations' shapes (all of them have one).
  bool Shaped() const { return !data_.empty() && data_.front().shaped; }

  double Scale(const std::vector<double>& scales, const StationData& d) const {
    return d.scale_index < 0 ? 1.0 : scales[static_cast<size_t>(d.scale_index)];
  }
  static const Eigen::Isometry3d& ZOf(const std::vector<Eigen::Isometry3d>& Z, const StationData& d) {
    return Z[static_cast<size_t>(d.z_index)];
  }

  // How Linearize treats the per-station information matrices W_i.
  enum class Weights {
    kRefresh,  // evaluate the station covariances at the new point and invert them
    kKeep,     // keep those of the last refresh: one fixed cost function while LM iterates
  };

  // Linearises at (X, Z, scales): the information matrices (per `weights`), the robust
  // weights, the normal matrix and the gradient. Returns the cost, or NaN when a station
  // covariance is not positive definite.
  //
  // The covariances depend on the point only through the lever arms of the noise (the
  // Jacobians in the measurements), which a step of the refinement hardly moves; holding them
  // within a round of minimisation keeps the cost that Levenberg-Marquardt compares steps on
  // the same function, and saves their inversion at every step. Each round starts with a
  // refresh, and the final linearisation is one, so the fixed point is that of covariances
  // evaluated at the solution.
  //
  // With s_i = r_i^T W_i r_i the cost sum rho(s_i) has gradient 2 sum rho' J^T W r; the
  // normal matrix keeps only the IRLS part sum rho' J^T W J. The rank-one rho'' terms of the
  // exact Hessian would speed up convergence near the optimum but make the first steps from
  // a far seed overshoot (rho'' < 0 in the tails), as Ceres also avoids.
  double Linearize(const Eigen::Isometry3d& X, const std::vector<Eigen::Isometry3d>& Z,
                   const std::vector<double>& scales, Weights weights) {
    normal_.setZero();
    gradient_.setZero();
    double cost = 0.0;
    StationResidual sr;
    std::array<int, kStationParams> idx{};
    for (size_t i = 0; i < data_.size(); ++i) {
      const StationData& d = data_[i];
      if (weights == Weights::kRefresh) {
        LinearizeStation(d, X, ZOf(Z, d), Scale(scales, d), &var_, &sr);
        if (!InvertSpd(sr.covariance, &information_[i])) return std::nan("");
      } else {
        LinearizeStation(d, X, ZOf(Z, d), Scale(scales, d), nullptr, &sr);
      }
      const double s = sr.residual.dot(information_[i] * sr.residual);
      const double w = loss_.Weight(s);
      squared_norms_[i] = s;
      weights_[i] = w;
      cost += loss_.Rho(s);

      const int cols = StationColumns(layout_, d.z_index, d.scale_index, &idx);
      const Matrix6x13d J = StationJacobian(sr, d.scale_index >= 0);
      const Eigen::Matrix<double, kStationParams, 6> JtW = w * J.transpose().lazyProduct(information_[i]);
      const Matrix13d block = JtW.lazyProduct(J);
      const Vector13d g = JtW * sr.residual;
      for (int a = 0; a < cols; ++a) {
        gradient_(idx[static_cast<size_t>(a)]) += g(a);
        for (int b = 0; b < cols; ++b) normal_(idx[static_cast<size_t>(a)], idx[static_cast<size_t>(b)]) += block(a, b);
      }
    }
    return cost;
  }

  // Cost at (X, Z, scales) with the information matrices of the last linearisation held
  // fixed, so that a trial step is compared with the current point on the same terms.
  double Cost(const Eigen::Isometry3d& X, const std::vector<Eigen::Isometry3d>& Z,
              const std::vector<double>& scales) const {
    double cost = 0.0;
    Prediction p;
    for (size_t i = 0; i < data_.size(); ++i) {
      Predict(data_[i], X, ZOf(Z, data_[i]), Scale(scales, data_[i]), &p);
      cost += loss_.Rho(p.r.dot(information_[i] * p.r));
    }
    return cost;
  }

  // Solves (N + lambda diag(N)) step = -g. Returns false when the damped matrix is not
  // positive definite.
  bool SolveDamped(double lambda) {
    damped_ = normal_;
    const double floor = 1e-12 * std::max(normal_.diagonal().maxCoeff(), 1e-300);
    for (int k = 0; k < dim_; ++k) {
      damped_(k, k) += lambda * std::max(normal_(k, k), floor);
    }
    llt_.compute(damped_);
    if (llt_.info() != Eigen::Success) return false;
    step_ = -gradient_;
    llt_.solveInPlace(step_);
    return step_.allFinite();
  }

  // Decrease of the IRLS quadratic model for the last step: -(2 g^T d + d^T N d).
  double PredictedDecrease() {
    normal_step_.noalias() = normal_ * step_;
    return -(2.0 * gradient_.dot(step_) + step_.dot(normal_step_));
  }

  const Eigen::VectorXd& step() const { return step_; }
  const Eigen::MatrixXd& normal() const { return normal_; }
  const Eigen::VectorXd& gradient() const { return gradient_; }

  // Smallest eigenvalue of the Jacobi-scaled normal matrix (unit diagonal).
  double ScaledMinEigenvalue() const {
    const Eigen::VectorXd d = normal_.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd scaled = d.asDiagonal() * normal_ * d.asDiagonal();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(scaled, Eigen::EigenvaluesOnly);
    if (es.info() != Eigen::Success) return 0.0;
    return es.eigenvalues()(0);
  }

  // Variance factor and residual statistics at the last linearisation.
  double WeightedSquaredSum() const {
    double sum = 0.0;
    for (size_t i = 0; i < data_.size(); ++i) sum += weights_[i] * squared_norms_[i];
    return sum;
  }
  int Outliers() const {
    return static_cast<int>(std::count_if(weights_.begin(), weights_.end(),
                                          [](double w) { return w < kOutlierWeight; }));
  }
  void RmsResiduals(const Eigen::Isometry3d& X, const std::vector<Eigen::Isometry3d>& Z,
                    const std::vector<double>& scales, double* rot_rad, double* trans_m) const {
    double rot = 0.0;
    double trans = 0.0;
    Prediction p;
    for (const StationData& d : data_) {
      Predict(d, X, ZOf(Z, d), Scale(scales, d), &p);
      rot += p.r.head<3>().squaredNorm();
      trans += p.r.tail<3>().squaredNorm();
    }
    const double n = static_cast<double>(data_.size());
    *rot_rad = std::sqrt(rot / n);
    *trans_m = std::sqrt(trans / n);
  }

  const std::vector<StationData>& data() const { return data_; }
  const std::vector<double>& weights() const { return weights_; }
  const NoiseVariances& noise() const { return var_; }
  // Of the last linearisation: station i's information matrix and robust weight.
  const Matrix6d& information(size_t i) const { return information_[i]; }
  double weight(size_t i) const { return weights_[i]; }
  void SetNoise(const NoiseVariances& var) { var_ = var; }

 private:
  std::vector<StationData> data_;
  Layout layout_;
  int dim_;
  NoiseVariances var_;
  Loss loss_;
  std::vector<Matrix6d, Eigen::aligned_allocator<Matrix6d>> information_;
  std::vector<double> weights_;
  std::vector<double> squared_norms_;
  Eigen::MatrixXd normal_;
  Eigen::VectorXd gradient_;
  Eigen::MatrixXd damped_;
  Eigen::VectorXd step_;
  Eigen::VectorXd normal_step_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
};

// X (R Exp(a), t + R b), each Z (R Exp(c), t + R d) and scales + e.
void ApplyStep(const Layout& layout, const Eigen::VectorXd& step, Eigen::Isometry3d* X,
               std::vector<Eigen::Isometry3d>* Z, std::vector<double>* scales) {
  X->translation() += X->linear() * step.segment<3>(3);
  X->linear() = X->linear() * ExpSO3(step.segment<3>(0));
  for (int z = 0; z < layout.num_z; ++z) {
    Eigen::Isometry3d& Zz = (*Z)[static_cast<size_t>(z)];
    Zz.translation() += Zz.linear() * step.segment<3>(layout.ZOffset(z) + 3);
    Zz.linear() = Zz.linear() * ExpSO3(step.segment<3>(layout.ZOffset(z)));
  }
  for (size_t k = 0; k < scales->size(); ++k) {
    (*scales)[k] += step(layout.ScaleOffset(static_cast<int>(k)));
  }
}

// Each Z0 from X0: the chordal mean of H_i X0 C_i over its stations (projection of the
// summed rotations) and the mean of the translations.
std::vector<Eigen::Isometry3d> InitialZ(const std::vector<StationData>& data, const Layout& layout,
                                        const Eigen::Isometry3d& X0, const std::vector<double>& scales) {
  std::vector<Eigen::Isometry3d> Z(static_cast<size_t>(layout.num_z), Eigen::Isometry3d::Identity());
  for (int z = 0; z < layout.num_z; ++z) {
    Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();
    Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
    int count = 0;
    for (const StationData& d : data) {
      if (d.z_index != z) continue;
      const double s = d.scale_index < 0 ? 1.0 : scales[static_cast<size_t>(d.scale_index)];
      const Eigen::Matrix3d R_HX = d.R_H * X0.linear();
      R_sum += R_HX * d.R_m;
      t_sum += R_HX * (s * d.t_m) + d.R_H * X0.translation() + d.t_H;
      ++count;
    }
    Z[static_cast<size_t>(z)].linear() = ProjectToSO3(R_sum);
    Z[static_cast<size_t>(z)].translation() = t_sum / static_cast<double>(std::max(count, 1));
  }
  return Z;
}

// Per-station residuals and covariance parts at (X, Z, scales), the input of the noise
// estimation (held fixed while the variances are estimated).
struct ResidualSample {
  Vector6d r;
  CovarianceParts parts;
  double weight;
  Matrix6x13d J;  // d r / d [X, its Z, its scale] (the scale column zero in metric mode)
  std::array<int, kStationParams> columns;  // their indices in the layout
  int num_columns;
};

std::vector<ResidualSample> SampleResiduals(const Problem& problem, const Eigen::Isometry3d& X,
                                            const std::vector<Eigen::Isometry3d>& Z,
                                            const std::vector<double>& scales) {
  std::vector<ResidualSample> samples(problem.data().size());
  StationResidual sr;
  for (size_t i = 0; i < samples.size(); ++i) {
    const StationData& d = problem.data()[i];
    LinearizeStation(d, X, Problem::ZOf(Z, d), problem.Scale(scales, d), &problem.noise(), &sr);
    ResidualSample& s = samples[i];
    s.r = sr.residual;
    StationCovarianceParts(sr, d.shaped ? &d.camera_shape : nullptr, &s.parts);
    s.weight = problem.weights()[i];
    s.J = StationJacobian(sr, d.scale_index >= 0);
    s.num_columns = StationColumns(problem.layout(), d.z_index, d.scale_index, &s.columns);
  }
  return samples;
}

// A starting point for the variances that does not depend on the length unit: the prior's
// ratios within the rotation components and within the translation components, each group
// scaled to the residuals at the seed. Robot rotation noise reaches the translation residual
// through the lever arm of the target, so the translation group is scaled to what remains.
NoiseVariances InitialNoise(const std::vector<ResidualSample>& samples, const NoiseVariances& prior) {
  double rot_sum = 0.0;
  double rot_pred = 0.0;
  double trans_sum = 0.0;
  double trans_from_rot = 0.0;
  double trans_pred = 0.0;
  for (const ResidualSample& s : samples) {
    rot_sum += s.r.head<3>().squaredNorm();
    trans_sum += s.r.tail<3>().squaredNorm();
    rot_pred += prior[0] * s.parts[0].topLeftCorner<3, 3>().trace() +
                prior[2] * s.parts[2].topLeftCorner<3, 3>().trace();
    trans_from_rot += prior[0] * s.parts[0].bottomRightCorner<3, 3>().trace() +
                      prior[2] * s.parts[2].bottomRightCorner<3, 3>().trace();
    trans_pred += prior[1] * s.parts[1].bottomRightCorner<3, 3>().trace() +
                  prior[3] * s.parts[3].bottomRightCorner<3, 3>().trace();
  }
  const double k_rot = rot_pred > 0.0 && rot_sum > 0.0 ? rot_sum / rot_pred : 1.0;
  double k_trans = 1.0;
  if (trans_pred > 0.0 && trans_sum > 0.0) {
    k_trans = std::max(trans_sum - k_rot * trans_from_rot, 1e-2 * trans_sum) / trans_pred;
  }
  return {k_rot * prior[0], k_trans * prior[1], k_rot * prior[2], k_trans * prior[3]};
}

// Weight (information, in log-variance units) of the prior that keeps the robot/camera ratio
// within the rotation components and within the translation components at that of the
// prior (RefinementOptions::noise), in every round alike: one unit, a standard deviation of a factor e. Where the residuals tell robot from
// camera noise (robot rotation noise reaches the translation residual through the lever arm
// of the target) their information is far larger and the prior hardly matters; where they
// cannot (robot and camera translation noise enter every residual alike) it fixes the ratio.
// The levels of rotation and translation noise carry no prior. Unit-free throughout. With the
// stations' camera shapes the one camera component (image noise) takes both places: robot
// rotation and robot translation are each held against the camera rotation and translation
// variance it implies (MeanCameraShape), so that neither collapses to zero where the shapes
// alone could explain the residuals, and the prior stays free of the length unit.
constexpr double kRatioPriorInformation = 1.0;

// One ratio prior: log(var[robot] / (camera_factor var[camera])) held near log_ratio.
struct RatioPrior {
  int robot;
  int camera;
  double camera_factor;
  double log_ratio;
};
using RatioPriors = std::array<RatioPrior, 2>;

// Robot against camera, in rotation and in translation, at the ratios of `prior`'s sigmas
// (RefinementOptions::noise).
RatioPriors MakeRatioPriors(const PoseNoise& prior, const std::vector<StationData>& data,
                            const std::vector<double>& scales) {
  const double rot = 2.0 * std::log(prior.robot_rot_rad / prior.camera_rot_rad);
  const double trans = 2.0 * std::log(prior.robot_trans_m / prior.camera_trans_m);
  if (data.empty() || !data.front().shaped) return {{{0, 2, 1.0, rot}, {1, 3, 1.0, trans}}};
  const ShapeMeans m = MeanCameraShape(data, scales);
  return {{{0, 2, m.rotation, rot}, {1, 2, m.translation, trans}}};
}
constexpr int kMaxNoiseScoringIterations = 50;
constexpr double kNoiseTolerance = 1e-2;  // a step of 1 % in a variance; the next would be ~20x smaller

// Variance components of S_i = sum_k var_k P_ik by restricted maximum likelihood (REML),
// Fisher scoring in eta = log(var) with the residuals held fixed. The score is
// g_k = 1/2 var_k sum_i w_i (r_i^T S^-1 P_ik S^-1 r_i - tr(S^-1 P_ik) + tr(N^-1 G_i^T P_ik G_i)),
// G_i = S_i^-1 J_i and N = sum_i w_i J_i^T S_i^-1 J_i the normal matrix of the fit: the last
// term is each station's share of the degrees of freedom the fitted X, Z and scales took,
// which fall mostly on the translation residuals (six of the twelve pose parameters move only
// those), so that the estimate is unbiased for each component rather than only overall. The
// information is approximated by F_kl = c/2 var_k var_l sum_i w_i tr(S^-1 P_ik S^-1 P_il),
// c = dof / (6 n), which sets the speed of the iteration, not its fixed point. The ratio
// prior (kRatioPriorInformation) is added to both; components with zero variance stay zero.
NoiseVariances EstimateNoise(const std::vector<ResidualSample>& samples, int dim,
                             const NoiseVariances& start, const RatioPriors& ratios, double c,
                             NoiseVariances* log_variance_var) {
  using Vector4 = Eigen::Matrix<double, kNoiseComponents, 1>;
  using Matrix4 = Eigen::Matrix<double, kNoiseComponents, kNoiseComponents>;
  // Per station: S^-1 and G = S^-1 J in its 13 columns (the scale column zero in metric
  // mode); fixed sizes throughout.
  std::vector<Matrix6d> S_inv(samples.size());
  std::vector<Matrix6x13d> G(samples.size());
  Eigen::MatrixXd N(dim, dim);
  Eigen::MatrixXd N_inv(dim, dim);
  NoiseVariances var = start;
  for (int iteration = 0; iteration < kMaxNoiseScoringIterations; ++iteration) {
    N.setZero();
    for (size_t i = 0; i < samples.size(); ++i) {
      const ResidualSample& s = samples[i];
      if (!InvertSpd(Combine(s.parts, var), &S_inv[i])) return start;
      G[i].noalias() = S_inv[i] * s.J;
      const Matrix13d block = s.weight * s.J.transpose().lazyProduct(G[i]);
      for (int a = 0; a < s.num_columns; ++a) {
        for (int b = 0; b < s.num_columns; ++b) {
          N(s.columns[static_cast<size_t>(a)], s.columns[static_cast<size_t>(b)]) += block(a, b);
        }
      }
    }
    const Eigen::LLT<Eigen::MatrixXd> n_llt(N);
    if (n_llt.info() != Eigen::Success) return start;
    N_inv = n_llt.solve(Eigen::MatrixXd::Identity(dim, dim));
    Vector4 g = Vector4::Zero();
    Matrix4 F = Matrix4::Zero();
    for (size_t i = 0; i < samples.size(); ++i) {
      const ResidualSample& s = samples[i];
      const Vector6d a = S_inv[i] * s.r;
      // tr(N^-1 G^T P G) = tr(P L) with L = G N^-1 G^T over the station's columns, formed
      // once per station.
      Matrix13d N_inv_station = Matrix13d::Zero();
      for (int p = 0; p < s.num_columns; ++p) {
        for (int q = 0; q < s.num_columns; ++q) {
          N_inv_station(p, q) = N_inv(s.columns[static_cast<size_t>(p)], s.columns[static_cast<size_t>(q)]);
        }
      }
      const Matrix6x13d GN = G[i].lazyProduct(N_inv_station);
      const Matrix6d L = GN.lazyProduct(G[i].transpose());
      std::array<Matrix6d, kNoiseComponents> Q;
      for (size_t k = 0; k < Q.size(); ++k) {
        Q[k].noalias() = S_inv[i] * s.parts[k];
        const double fitted = s.parts[k].cwiseProduct(L).sum();
        g(static_cast<int>(k)) +=
            0.5 * s.weight * var[k] * (a.dot(s.parts[k] * a) - Q[k].trace() + fitted);
      }
      for (size_t k = 0; k < Q.size(); ++k) {
        for (size_t l = 0; l <= k; ++l) {
          const double f = 0.5 * c * s.weight * var[k] * var[l] * (Q[k].cwiseProduct(Q[l].transpose())).sum();
          F(static_cast<int>(k), static_cast<int>(l)) += f;
          if (l != k) F(static_cast<int>(l), static_cast<int>(k)) += f;
        }
      }
    }
    for (const RatioPrior& r : ratios) {
      const double robot = var[static_cast<size_t>(r.robot)];
      const double camera = var[static_cast<size_t>(r.camera)] * r.camera_factor;
      if (!(robot > 0.0 && camera > 0.0 && std::isfinite(r.log_ratio))) continue;
      Vector4 e = Vector4::Zero();
      e(r.robot) = 1.0;
      e(r.camera) = -1.0;
      const double drift = std::log(robot / camera) - r.log_ratio;
      F += kRatioPriorInformation * e * e.transpose();
      g -= kRatioPriorInformation * drift * e;
    }
    // Components held at zero have no row; solve on the others.
    std::array<int, kNoiseComponents> active{};
    int m = 0;
    for (int k = 0; k < kNoiseComponents; ++k) {
      if (var[static_cast<size_t>(k)] > 0.0) active[static_cast<size_t>(m++)] = k;
    }
    Eigen::MatrixXd Fa(m, m);
    Eigen::VectorXd ga(m);
    for (int a = 0; a < m; ++a) {
      ga(a) = g(active[static_cast<size_t>(a)]);
      for (int b = 0; b < m; ++b) Fa(a, b) = F(active[static_cast<size_t>(a)], active[static_cast<size_t>(b)]);
    }
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(Fa);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0)) return var;
    Eigen::VectorXd step = ldlt.solve(ga);
    if (!step.allFinite()) return var;
    // The variance of each log-variance estimate: the diagonal of the inverse information.
    const Eigen::MatrixXd Fa_inv = ldlt.solve(Eigen::MatrixXd::Identity(m, m));
    log_variance_var->fill(0.0);
    for (int a = 0; a < m; ++a) (*log_variance_var)[static_cast<size_t>(active[static_cast<size_t>(a)])] = Fa_inv(a, a);
    const double largest = step.lpNorm<Eigen::Infinity>();
    if (largest > 1.0) step /= largest;  // at most a factor e per iteration
    for (int a = 0; a < m; ++a) var[static_cast<size_t>(active[static_cast<size_t>(a)])] *= std::exp(step(a));
    if (largest < kNoiseTolerance) break;
  }
  return var;
}

std::string NonFiniteStationMessage(const char* what, size_t index, const Station& s) {
  std::ostringstream os;
  os << "station " << index << " (utime " << s.utime << "): " << what
     << " is not a finite rigid transform";
  return os.str();
}

RefinementResult Fail(RefinementResult result, std::string message) {
  result.status = RefinementResult::Status::kFailed;
  result.message = std::move(message);
  return result;
}

}  // namespace

void RefinementOptions::Validate() const {
  std::vector<std::string> problems;
  auto require = [&problems](bool ok, const char* field, double value, const char* rule) {
    if (ok) return;
    std::ostringstream os;
    os << "refinement." << field << " " << rule << ", got " << value;
    problems.push_back(os.str());
  };
  auto finite = [](double v) { return std::isfinite(v); };
  require(finite(loss_scale) && loss_scale > 0.0, "loss_scale", loss_scale, "must be > 0");
  require(max_iterations >= 1, "max_iterations", max_iterations, "must be >= 1");
  require(max_noise_rounds >= 1, "max_noise_rounds", max_noise_rounds, "must be >= 1");
  require(finite(tolerance) && tolerance > 0.0, "tolerance", tolerance, "must be > 0");
  auto require_noise = [&](const PoseNoise& n, const std::string& name) {
    const auto field = [&name](const char* f) { return name + "." + f; };
    require(finite(n.robot_rot_rad) && n.robot_rot_rad >= 0.0, field("robot_rot_rad").c_str(),
            n.robot_rot_rad, "must be >= 0");
    require(finite(n.robot_trans_m) && n.robot_trans_m >= 0.0, field("robot_trans_m").c_str(),
            n.robot_trans_m, "must be >= 0");
    require(finite(n.camera_rot_rad) && n.camera_rot_rad >= 0.0, field("camera_rot_rad").c_str(),
            n.camera_rot_rad, "must be >= 0");
    require(finite(n.camera_trans_m) && n.camera_trans_m >= 0.0, field("camera_trans_m").c_str(),
            n.camera_trans_m, "must be >= 0");
    // A station covariance is positive definite only if some noise reaches each block.
    require(n.camera_rot_rad > 0.0 || n.robot_rot_rad > 0.0, field("camera_rot_rad").c_str(),
            n.camera_rot_rad, "must be > 0 when robot_rot_rad is 0");
    require(n.camera_trans_m > 0.0 || n.robot_trans_m > 0.0, field("camera_trans_m").c_str(),
            n.camera_trans_m, "must be > 0 when robot_trans_m is 0");
  };
  require(finite(noise.camera_pixel_sigma) && noise.camera_pixel_sigma >= 0.0,
          "noise.camera_pixel_sigma", noise.camera_pixel_sigma, "must be >= 0");
  require_noise(noise, "noise");
  if (initial_noise) require_noise(*initial_noise, "initial_noise");
  if (problems.empty()) return;
  std::string message = problems.front();
  for (size_t k = 1; k < problems.size(); ++k) message += "; " + problems[k];
  throw std::invalid_argument(message);
}

StationResidual EvaluateStationResidual(const Station& station, Setup setup,
                                        const Eigen::Isometry3d& X, const Eigen::Isometry3d& Z,
                                        double scale, const PoseNoise& noise) {
  StationResidual out;
  const bool shaped = !station.camera_covariance.isZero(0.0) && noise.camera_pixel_sigma > 0.0;
  const NoiseVariances var = Variances(noise, shaped);
  LinearizeStation(MakeStationData(station, setup, shaped), X, Z, scale, &var, &out);
  return out;
}

namespace {

// Checks the inputs and builds the per-station data; scale k belongs to the k-th smallest
// segment id. Returns false with the failure in *result.
bool PrepareStations(const std::vector<Station>& stations, Setup setup,
                     const Eigen::Isometry3d& X0, const std::vector<double>& scales0,
                     std::vector<StationData>* data, RefinementResult* result) {
  const size_t n = stations.size();
  if (n < 3) {
    *result = Fail(*result, "refinement needs at least 3 stations, got " + std::to_string(n));
    return false;
  }
  if (!IsValidRigid(X0)) {
    *result = Fail(*result, "X0 is not a finite rigid transform");
    return false;
  }
  for (size_t i = 0; i < n; ++i) {
    if (!IsValidRigid(stations[i].T_base_ee)) {
      *result = Fail(*result, NonFiniteStationMessage("T_base_ee", i, stations[i]));
      return false;
    }
    if (!IsValidRigid(stations[i].T_cam_ref)) {
      *result = Fail(*result, NonFiniteStationMessage("T_cam_ref", i, stations[i]));
      return false;
    }
  }
  std::vector<int> segment_ids;
  const bool unknown_scale = !scales0.empty();
  if (unknown_scale) {
    for (const Station& s : stations) segment_ids.push_back(s.segment);
    std::sort(segment_ids.begin(), segment_ids.end());
    segment_ids.erase(std::unique(segment_ids.begin(), segment_ids.end()), segment_ids.end());
    if (segment_ids.size() != scales0.size()) {
      *result = Fail(*result, "scales0 has " + std::to_string(scales0.size()) +
                                  " entries but the stations have " +
                                  std::to_string(segment_ids.size()) + " segments");
      return false;
    }
    for (size_t k = 0; k < scales0.size(); ++k) {
      if (!(std::isfinite(scales0[k]) && scales0[k] > 0.0)) {
        *result = Fail(*result, "scales0[" + std::to_string(k) + "] must be finite and > 0, got " +
                                    std::to_string(scales0[k]));
        return false;
      }
    }
  }
  // The camera shapes are used when every station has one (a mixed set would weigh the two
  // kinds of station by two incomparable noise levels).
  const bool shaped = std::all_of(stations.begin(), stations.end(), [](const Station& s) {
    return !s.camera_covariance.isZero(0.0);
  });
  data->reserve(n);
  for (const Station& s : stations) {
    data->push_back(MakeStationData(s, setup, shaped));
    if (unknown_scale) {
      data->back().scale_index = static_cast<int>(
          std::lower_bound(segment_ids.begin(), segment_ids.end(), s.segment) -
          segment_ids.begin());
      data->back().z_index = data->back().scale_index;
    }
  }
  return true;
}

// The estimate Levenberg-Marquardt moves.
struct Estimate {
  Eigen::Isometry3d X;
  std::vector<Eigen::Isometry3d> Z;  // one per reference frame (Layout::num_z)
  std::vector<double> scales;
};

struct MinimizeOutcome {
  bool ok = false;
  bool converged = false;
  int iterations = 0;
  double cost = 0.0;
  std::string message;  // why it failed
};

// Levenberg-Marquardt with Nielsen's damping update from *estimate, under the problem's
// current noise; the problem is linearised there (weights refreshed), with cost `cost`. The
// step is measured in units of each parameter's own scale (the square root of its
// normal-matrix diagonal), so that the stopping rule does not depend on the length unit.
MinimizeOutcome Minimize(Problem* problem, const RefinementOptions& options, double cost,
                         Estimate* estimate) {
  MinimizeOutcome out;
  Estimate trial = *estimate;
  double lambda = kInitialDamping;
  double nu = 2.0;
  while (out.iterations < options.max_iterations && !out.converged) {
    if (cost == 0.0 || problem->gradient().lpNorm<Eigen::Infinity>() == 0.0) {
      out.converged = true;  // exactly at the optimum: nothing to solve
      break;
    }
    ++out.iterations;
    if (!problem->SolveDamped(lambda)) {
      lambda *= nu;
      nu *= 2.0;
      if (lambda > kMaxDamping) {
        out.message = "the damped normal equations have no solution";
        return out;
      }
      continue;
    }
    const double step_norm =
        (problem->step().cwiseProduct(problem->normal().diagonal().cwiseMax(0.0).cwiseSqrt()))
            .lpNorm<Eigen::Infinity>();
    trial = *estimate;
    ApplyStep(problem->layout(), problem->step(), &trial.X, &trial.Z, &trial.scales);
    const double trial_cost = problem->Cost(trial.X, trial.Z, trial.scales);
    const double decrease = cost - trial_cost;
    if (std::isfinite(trial_cost) && decrease > 0.0) {
      const double gain = decrease / std::max(problem->PredictedDecrease(), 1e-300);
      lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * gain - 1.0, 3));
      nu = 2.0;
      *estimate = trial;
      const bool small = decrease <= options.tolerance * cost && step_norm <= options.tolerance;
      cost = problem->Linearize(estimate->X, estimate->Z, estimate->scales, Problem::Weights::kKeep);
      out.converged = small;
    } else {
      // No decrease: either the step is already below the tolerance or no step decreases
      // the cost (it is at its rounding floor), or the model is poor and the damping grows.
      lambda *= nu;
      nu *= 2.0;
      out.converged = step_norm <= options.tolerance || lambda > kMaxDamping;
    }
  }
  out.ok = true;
  out.cost = cost;
  return out;
}

// Rounds of minimisation and noise estimation (RefinementOptions::max_noise_rounds): each
// round re-weights the stations by the noise the previous round's residuals imply, until the
// variances settle to this largest relative change, a small fraction of their own
// uncertainty (sqrt(2 / dof), 8 % at 300 stations).
constexpr double kNoiseRoundTolerance = 1e-3;

double LargestRelativeChange(const NoiseVariances& a, const NoiseVariances& b) {
  double largest = 0.0;
  for (size_t k = 0; k < a.size(); ++k) {
    if (a[k] > 0.0) largest = std::max(largest, std::abs(std::log(b[k] / a[k])));
  }
  return largest;
}

// The X block of the inverse normal matrix times the variance factor sum w s / dof (none for
// dof 0), and the standard deviations of the scales.
bool XCovariance(const Problem& problem, int dof, Matrix6d* covariance, std::vector<double>* scale_stddevs) {
  const Eigen::LLT<Eigen::MatrixXd> llt(problem.normal());
  if (llt.info() != Eigen::Success) return false;
  const double variance_factor =
      dof > 0 ? problem.WeightedSquaredSum() / static_cast<double>(dof) : 1.0;
  const Eigen::MatrixXd inverse = llt.solve(Eigen::MatrixXd::Identity(problem.Dim(), problem.Dim()));
  *covariance = variance_factor * inverse.topLeftCorner<6, 6>();
  *covariance = 0.5 * (*covariance + covariance->transpose()).eval();
  scale_stddevs->clear();
  for (int k = 0; k < problem.layout().num_scales; ++k) {
    const int j = problem.layout().ScaleOffset(k);
    scale_stddevs->push_back(std::sqrt(variance_factor * inverse(j, j)));
  }
  return true;
}

// The misfit of GeneralisedMisfit from residuals and Jacobian already whitened by C
// (L^-1 r and L^-1 J, C = L L^T).
double WhitenedMisfit(const Eigen::MatrixXd& Jw, const Eigen::VectorXd& rw) {
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(Jw);
  const Eigen::Index dof = rw.size() - qr.rank();
  if (dof <= 0) return std::nan("");
  return (rw - Jw * qr.solve(rw)).squaredNorm() / static_cast<double>(dof);
}

// The residuals' misfit against their joint covariance C (6n square, positive definite): the
// generalised least-squares residual of the linearised model r + J d, whitened by C, squared,
// per degree of freedom (6n - rank J). Whatever the fit's own weights, this is chi-square over
// its degrees of freedom when C is right: the parameters (X, each segment's world frame and
// scale) take up exactly the errors that they can explain, so neither the reconstruction's
// gauge nor the errors common to many stations inflate or deflate it. NaN when C is not
// positive definite (a zero robot noise: the held keyframe's block is then zero) or no
// degree of freedom is left.
double GeneralisedMisfit(const Eigen::MatrixXd& C, const Eigen::MatrixXd& J, const Eigen::VectorXd& r) {
  const Eigen::LLT<Eigen::MatrixXd> llt(C);
  if (llt.info() != Eigen::Success) return std::nan("");
  return WhitenedMisfit(llt.matrixL().solve(J), llt.matrixL().solve(r));
}

// The stations' residuals at `e` stacked (6 per station, in order), with their Jacobian over
// the parameters and their joint covariance C: each station's robot part, plus its camera
// part from the joint covariance that covers it (J_cam,i C_ij J_cam,j^T within one joint
// covariance) or from the fitted noise when none does. For the sandwich also M0, the gradient
// covariance sum A_i Cov(r_i) A_i^T of the parts outside the joint covariances, and per joint
// covariance B, its stations' A_i J_cam,i side by side (A_i = w_i J_i^T W_i, the station's
// share of the gradient per unit residual), so that the joint part is B C_b B^T.
struct StackedStations {
  Eigen::MatrixXd C, J, M0;
  Eigen::VectorXd r;
  std::vector<Eigen::MatrixXd> B;
  int covered = 0;  // stations a joint covariance covers
};

// Fills *out at `e`. False when a stamp is in two joint covariances, or two stations share a
// covered stamp: which pose a covariance entry belongs to is then unknown (nothing is used).
bool StackStations(const Problem& problem, const Estimate& e, const std::vector<Station>& stations,
                   const std::vector<CameraPoseCovariance>& correlated, StackedStations* out) {
  const int dim = problem.Dim();
  std::unordered_map<int64_t, std::pair<size_t, Eigen::Index>> where;  // utime -> (block, row)
  out->B.assign(correlated.size(), Eigen::MatrixXd());
  for (size_t b = 0; b < correlated.size(); ++b) {
    for (size_t k = 0; k < correlated[b].utimes.size(); ++k) {
      if (!where.emplace(correlated[b].utimes[k], std::make_pair(b, static_cast<Eigen::Index>(6 * k))).second) return false;
    }
    out->B[b] = Eigen::MatrixXd::Zero(dim, correlated[b].covariance.rows());
  }
  std::unordered_map<int64_t, int> stamps;
  for (const Station& st : stations) {
    if (++stamps[st.utime] > 1 && where.count(st.utime)) return false;
  }
  const NoiseVariances& var = problem.noise();
  const Eigen::Index rows = 6 * static_cast<Eigen::Index>(problem.data().size());
  out->C = Eigen::MatrixXd::Zero(rows, rows);
  out->J = Eigen::MatrixXd::Zero(rows, dim);
  out->r.resize(rows);
  out->M0 = Eigen::MatrixXd::Zero(dim, dim);
  out->covered = 0;
  Eigen::MatrixXd A(dim, 6);
  StationResidual sr;
  CovarianceParts parts;
  std::array<int, kStationParams> idx{};
  struct Covered {
    size_t block;
    Eigen::Index at;
    Eigen::Index row;
    Matrix6d J_camera;
  };
  std::vector<Covered> covered_at;
  for (size_t i = 0; i < problem.data().size(); ++i) {
    const StationData& d = problem.data()[i];
    LinearizeStation(d, e.X, Problem::ZOf(e.Z, d), problem.Scale(e.scales, d), &var, &sr);
    StationCovarianceParts(sr, d.shaped ? &d.camera_shape : nullptr, &parts);
    const int cols = StationColumns(problem.layout(), d.z_index, d.scale_index, &idx);
    const Eigen::Matrix<double, 6, kStationParams> jacobian = StationJacobian(sr, d.scale_index >= 0);
    const Eigen::Matrix<double, kStationParams, 6> a =
        problem.weight(i) * jacobian.transpose() * problem.information(i);
    const Eigen::Index row = 6 * static_cast<Eigen::Index>(i);
    A.setZero();
    for (int c = 0; c < cols; ++c) {
      A.row(idx[static_cast<size_t>(c)]) += a.row(c);
      out->J.block<6, 1>(row, idx[static_cast<size_t>(c)]) += jacobian.col(c);
    }
    out->r.segment<6>(row) = sr.residual;
    const Matrix6d robot = var[0] * parts[0] + var[1] * parts[1];
    out->M0 += A * robot * A.transpose();
    out->C.block<6, 6>(row, row) += robot;
    const auto it = where.find(stations[i].utime);
    if (it != where.end()) {
      const Eigen::Index at = it->second.second;
      out->B[it->second.first].middleCols<6>(at) = A * sr.J_camera;
      covered_at.push_back(Covered{it->second.first, at, row, sr.J_camera});
      ++out->covered;
    } else {
      const Matrix6d camera = var[2] * parts[2] + var[3] * parts[3];
      out->M0 += A * camera * A.transpose();
      out->C.block<6, 6>(row, row) += camera;
    }
  }
  for (const Covered& p : covered_at) {
    for (const Covered& q : covered_at) {
      if (q.block != p.block) continue;
      out->C.block<6, 6>(p.row, q.row) +=
          p.J_camera * correlated[p.block].covariance.block<6, 6>(p.at, q.at) * q.J_camera.transpose();
    }
  }
  return true;
}

// The sandwich covariance (RefinementResult::covariance) from StackStations at the last
// linearisation's weights: N^-1 M N^-1 with M = M0 + sum_b B_b C_b B_b^T, the joint
// covariances scaled by *variance_factor (GeneralisedMisfit over the stacked C) when it is
// above 1. Returns the number of stations covered (0 when StackStations refused), or -1 when
// N is not positive definite.
int SandwichCovariance(const Problem& problem, const Estimate& e, const std::vector<Station>& stations,
                       const std::vector<CameraPoseCovariance>& correlated, Matrix6d* covariance,
                       std::vector<double>* scale_stddevs, double* variance_factor) {
  StackedStations st;
  if (!StackStations(problem, e, stations, correlated, &st)) return 0;
  *variance_factor = GeneralisedMisfit(st.C, st.J, st.r);  // NaN: untested (the status test says so)
  Eigen::MatrixXd M = st.M0;
  for (size_t b = 0; b < correlated.size(); ++b) {
    M += std::max(1.0, *variance_factor) * (st.B[b] * correlated[b].covariance * st.B[b].transpose());
  }
  const int dim = problem.Dim();
  const Eigen::LLT<Eigen::MatrixXd> llt(problem.normal());
  if (llt.info() != Eigen::Success) return -1;
  const Eigen::MatrixXd inverse = llt.solve(Eigen::MatrixXd::Identity(dim, dim));
  const Eigen::MatrixXd sandwich = inverse * M * inverse;
  *covariance = sandwich.topLeftCorner<6, 6>();
  *covariance = 0.5 * (*covariance + covariance->transpose()).eval();
  scale_stddevs->clear();
  for (int k = 0; k < problem.layout().num_scales; ++k) {
    const int j = problem.layout().ScaleOffset(k);
    scale_stddevs->push_back(std::sqrt(sandwich(j, j)));
  }
  return st.covered;
}

// The stacked stations' covariance with each station's rows and columns scaled by
// 1 / sqrt(w_i), its robust weight at the last linearisation (a down-weighted station counts
// as a noisier one), and its Cholesky factor; false when it is not positive definite.
bool WeightedJointCovariance(const Problem& problem, StackedStations* st, Eigen::LLT<Eigen::MatrixXd>* llt) {
  Eigen::VectorXd s(st->r.size());
  for (size_t i = 0; i < problem.data().size(); ++i) {
    const double w = problem.weight(i);
    if (!(w > 0.0) || !std::isfinite(w)) return false;
    s.segment<6>(6 * static_cast<Eigen::Index>(i)).setConstant(1.0 / std::sqrt(w));
  }
  st->C = s.asDiagonal() * st->C * s.asDiagonal();
  if (!st->C.allFinite() || !st->J.allFinite() || !st->r.allFinite()) return false;
  llt->compute(st->C);
  return llt->info() == Eigen::Success;
}

// The generalised least-squares problem whitened by a Cholesky factor L of a weighted joint
// covariance: Jw = L^-1 J, rw = L^-1 r, the cost |rw|^2.
struct Whitened {
  Eigen::MatrixXd Jw;
  Eigen::VectorXd rw;
  double cost = 0.0;
  int covered = 0;  // stations a joint covariance covers
};
bool WhitenBy(const Eigen::LLT<Eigen::MatrixXd>& llt, const StackedStations& st, Whitened* out) {
  out->Jw = llt.matrixL().solve(st.J);
  out->rw = llt.matrixL().solve(st.r);
  out->cost = out->rw.squaredNorm();
  out->covered = st.covered;
  return std::isfinite(out->cost) && out->Jw.allFinite();
}

// StackStations at `e` whitened by its own weighted joint covariance (*llt its factor). False
// when StackStations refuses, no station is covered, or the covariance is not positive
// definite.
bool Whiten(const Problem& problem, const Estimate& e, const std::vector<Station>& stations,
            const std::vector<CameraPoseCovariance>& correlated, Whitened* out, Eigen::LLT<Eigen::MatrixXd>* llt) {
  StackedStations st;
  return StackStations(problem, e, stations, correlated, &st) && st.covered > 0 &&
         WeightedJointCovariance(problem, &st, llt) && WhitenBy(*llt, st, out);
}

// Gauss-Newton on the generalised least-squares cost r^T C^-1 r of StackStations (the
// stations' joint covariance, robust weights as in WeightedJointCovariance), from *e, the
// minimum of the per-station cost: the camera poses of one reconstruction rest on the same
// structure, so their errors are correlated, and weighting each station on its own takes a
// pose error common to the stations for the hand-eye transform's (on a chessboard's
// corners without its model, 1.4 to 4.4 times the translation error). C is evaluated at *e
// and held (its dependence on the point, through the lever arms, is neglected as in the
// per-station rounds). A step that does not lower the cost is halved, up to
// kGeneralisedHalvings times. Settled when the decrease the linearisation predicts, |Jw d|^2,
// falls below kGeneralisedTolerance of the cost within kGeneralisedSteps steps; *e is then
// the settled point. Otherwise (no joint covariance covers a station, theirs is not positive
// definite, no step helps, or the steps run out) *e is left as it was and false returned:
// the per-station fit and its sandwich stand.
constexpr int kGeneralisedSteps = 10;
constexpr int kGeneralisedHalvings = 5;
constexpr double kGeneralisedTolerance = 1e-10;
bool GeneralisedFit(const Problem& problem, const std::vector<Station>& stations,
                    const std::vector<CameraPoseCovariance>& correlated, Estimate* e) {
  Eigen::LLT<Eigen::MatrixXd> llt;  // C at *e, held
  Whitened now;
  if (!Whiten(problem, *e, stations, correlated, &now, &llt)) return false;
  Estimate at = *e;
  for (int step = 0; step < kGeneralisedSteps; ++step) {
    const Eigen::VectorXd d = -now.Jw.colPivHouseholderQr().solve(now.rw);
    if (!d.allFinite()) return false;
    if ((now.Jw * d).squaredNorm() <= kGeneralisedTolerance * now.cost) {
      *e = at;
      return true;
    }
    bool lowered = false;
    double t = 1.0;
    for (int halving = 0; halving <= kGeneralisedHalvings && !lowered; ++halving, t *= 0.5) {
      Estimate trial = at;
      ApplyStep(problem.layout(), t * d, &trial.X, &trial.Z, &trial.scales);
      StackedStations next_st;
      Whitened next;
      if (StackStations(problem, trial, stations, correlated, &next_st) && WhitenBy(llt, next_st, &next) &&
          next.cost < now.cost) {
        at = trial;
        now = std::move(next);
        lowered = true;
      }
    }
    if (!lowered) return false;
  }
  return false;
}

// At GeneralisedFit's settled point: the X block of (J^T C^-1 J)^-1 times max(1, the misfit),
// the misfit (the whitened residual per degree of freedom, as GeneralisedMisfit, over the
// weighted C) in *variance_factor, and the scales' standard deviations. Returns the stations
// covered, or -1 when Whiten fails or the normal matrix is not positive definite (the
// sandwich then stands in).
int GeneralisedCovariance(const Problem& problem, const Estimate& e, const std::vector<Station>& stations,
                          const std::vector<CameraPoseCovariance>& correlated, Matrix6d* covariance,
                          std::vector<double>* scale_stddevs, double* variance_factor) {
  Whitened w;
  Eigen::LLT<Eigen::MatrixXd> llt;
  if (!Whiten(problem, e, stations, correlated, &w, &llt)) return -1;
  const Eigen::LLT<Eigen::MatrixXd> normal(w.Jw.transpose() * w.Jw);
  if (normal.info() != Eigen::Success) return -1;
  *variance_factor = WhitenedMisfit(w.Jw, w.rw);
  const double factor = std::isfinite(*variance_factor) ? std::max(1.0, *variance_factor) : 1.0;
  const Eigen::MatrixXd inverse = factor * normal.solve(Eigen::MatrixXd::Identity(problem.Dim(), problem.Dim()));
  if (!inverse.allFinite()) return -1;
  *covariance = inverse.topLeftCorner<6, 6>();
  *covariance = 0.5 * (*covariance + covariance->transpose()).eval();
  scale_stddevs->clear();
  for (int k = 0; k < problem.layout().num_scales; ++k) {
    const int j = problem.layout().ScaleOffset(k);
    scale_stddevs->push_back(std::sqrt(inverse(j, j)));
  }
  return w.covered;
}

}  // namespace

RefinementResult RefineHandEye(const std::vector<Station>& stations, Setup setup,
                               const Eigen::Isometry3d& X0, const std::vector<double>& scales0,
                               const RefinementOptions& options,
                               const std::vector<CameraPoseCovariance>& correlated) {
  options.Validate();
  for (size_t b = 0; b < correlated.size(); ++b) {
    const Eigen::Index n = 6 * static_cast<Eigen::Index>(correlated[b].utimes.size());
    if (correlated[b].covariance.rows() != n || correlated[b].covariance.cols() != n ||
        !correlated[b].covariance.allFinite()) {
      throw std::invalid_argument("RefineHandEye: joint camera covariance " + std::to_string(b) + " is not finite or is " +
                                  std::to_string(correlated[b].covariance.rows()) + "x" +
                                  std::to_string(correlated[b].covariance.cols()) + " for " +
                                  std::to_string(correlated[b].utimes.size()) + " stations");
    }
  }
  RefinementResult result;
  result.X = X0;
  result.scales = scales0;
  result.noise = options.noise;

  std::vector<StationData> data;
  if (!PrepareStations(stations, setup, X0, scales0, &data, &result)) return result;
  const int n = static_cast<int>(stations.size());
  const int num_scales = static_cast<int>(scales0.size());
  const int dof = 6 * n - RefinementParameters(num_scales);
  Layout layout;
  layout.num_z = std::max(num_scales, 1);
  layout.num_scales = num_scales;
  Problem problem(std::move(data), layout, options);
  Estimate estimate{X0, InitialZ(problem.data(), layout, X0, scales0), scales0};
  result.Z = estimate.Z.front();
  result.Zs = estimate.Z;

  const NoiseVariances prior = problem.noise();  // scaled to the residuals for the start
  if (options.estimate_noise) {
    // A start from a fit without shapes has no image-noise level: the prior's is taken.
    const bool usable_start = options.initial_noise &&
                              (!problem.Shaped() || options.initial_noise->camera_pixel_sigma > 0.0);
    problem.SetNoise(usable_start
                         ? Variances(*options.initial_noise, problem.Shaped())
                         : InitialNoise(SampleResiduals(problem, estimate.X, estimate.Z, estimate.scales),
                                        prior));
  }
  result.initial_cost = problem.Linearize(estimate.X, estimate.Z, estimate.scales, Problem::Weights::kRefresh);
  if (!std::isfinite(result.initial_cost)) {
    return Fail(result, "the station covariance is not positive definite at the seed");
  }
  if (problem.ScaledMinEigenvalue() < kRankTol) {
    return Fail(result,
                "the normal matrix is singular at the seed: the stations do not determine X "
                "(too little rotation, or all rotations about one axis)");
  }

  MinimizeOutcome outcome;
  NoiseVariances noise_uncertainty{};  // variance of each estimated log-variance
  double round_cost = result.initial_cost;
  for (int round = 0; round < options.max_noise_rounds; ++round) {
    RefinementOptions budget = options;  // max_iterations counts over all rounds
    budget.max_iterations = options.max_iterations - outcome.iterations;
    if (budget.max_iterations <= 0) break;
    const MinimizeOutcome step = Minimize(&problem, budget, round_cost, &estimate);
    if (!step.ok) return Fail(result, step.message);
    outcome.iterations += step.iterations;
    outcome.converged = step.converged;
    outcome.cost = step.cost;
    ++result.noise_rounds;
    if (!options.estimate_noise) break;
    const NoiseVariances next =
        EstimateNoise(SampleResiduals(problem, estimate.X, estimate.Z, estimate.scales),
                      problem.Dim(), problem.noise(), MakeRatioPriors(options.noise, problem.data(), estimate.scales),
                      static_cast<double>(dof) / (6.0 * n), &noise_uncertainty);
    const bool settled = LargestRelativeChange(problem.noise(), next) < kNoiseRoundTolerance;
    problem.SetNoise(next);
    if (settled || round + 1 == options.max_noise_rounds) break;
    round_cost = problem.Linearize(estimate.X, estimate.Z, estimate.scales, Problem::Weights::kRefresh);
    if (!std::isfinite(round_cost)) {
      return Fail(result, "a station covariance is not positive definite at the new noise");
    }
  }
  // Linearised at the final noise, for the covariance and the statistics.
  outcome.cost = problem.Linearize(estimate.X, estimate.Z, estimate.scales, Problem::Weights::kRefresh);
  // Joint covariances that are the measurement model weight the fit; estimated ones only
  // the covariance (CameraPoseCovariance::weights_fit).
  const bool generalised =
      options.generalised && !correlated.empty() && std::all_of(correlated.begin(), correlated.end(),
                                         [](const CameraPoseCovariance& c) { return c.weights_fit; });
  // The weighted covariance only for the weighted fit's settled point; otherwise the
  // per-station fit stands with its sandwich.
  const bool settled = generalised && GeneralisedFit(problem, stations, correlated, &estimate);
  if (settled) {
    outcome.cost = problem.Linearize(estimate.X, estimate.Z, estimate.scales, Problem::Weights::kRefresh);
  }

  result.X = estimate.X;
  result.Z = estimate.Z.front();
  result.Zs = estimate.Z;
  result.scales = estimate.scales;
  result.noise = Sigmas(problem.noise(), problem.data(), estimate.scales);
  result.iterations = outcome.iterations;
  result.final_cost = outcome.cost;
  result.outliers = problem.Outliers();
  double rot_rad = 0.0;
  problem.RmsResiduals(estimate.X, estimate.Z, estimate.scales, &rot_rad, &result.translation_m_rms);
  result.rotation_deg_rms = rot_rad * 180.0 / M_PI;

  if (problem.ScaledMinEigenvalue() < kRankTol) {
    return Fail(result, "the normal matrix is singular at the solution: X is not determined");
  }
  int covariance_dof = dof;
  if (options.estimate_noise) {
    // The covariance predicts the error of X given the noise, which itself was estimated
    // from a few dozen residuals: with relative uncertainty v_k on variance k the error
    // exceeds the plug-in prediction by about 1 + v_k (E[sigma^2 / sigma_hat^2]), so each
    // variance is inflated by that before the covariance is formed. The estimated noise
    // already sets the level: no variance factor on top.
    NoiseVariances inflated = problem.noise();
    for (size_t k = 0; k < inflated.size(); ++k) inflated[k] *= 1.0 + noise_uncertainty[k];
    problem.SetNoise(inflated);
    problem.Linearize(estimate.X, estimate.Z, estimate.scales, Problem::Weights::kRefresh);
    covariance_dof = 0;
  }
  if (!XCovariance(problem, covariance_dof, &result.covariance, &result.scale_stddevs)) {
    return Fail(result, "the normal matrix is not positive definite at the solution");
  }
  if (!correlated.empty()) {
    result.correlated_stations =
        settled ? GeneralisedCovariance(problem, estimate, stations, correlated, &result.covariance,
                                            &result.scale_stddevs, &result.correlated_variance_factor)
                    : -1;
    if (result.correlated_stations < 0) {
      result.correlated_stations =
          SandwichCovariance(problem, estimate, stations, correlated, &result.covariance, &result.scale_stddevs,
                             &result.correlated_variance_factor);
    }
    if (result.correlated_stations < 0) return Fail(result, "the normal matrix is not positive definite at the solution");
  }

  std::ostringstream os;
  if (outcome.converged) {
    result.status = RefinementResult::Status::kConverged;
    os << "converged after " << outcome.iterations << " iterations";
  } else {
    result.status = RefinementResult::Status::kMaxIterations;
    os << "stopped after max_iterations = " << options.max_iterations
       << " before the tolerance was met";
  }
  if (options.estimate_noise) os << " in " << result.noise_rounds << " noise round(s)";
  os << "; cost " << result.initial_cost << " -> " << result.final_cost << ", " << result.outliers
     << " outlier station(s)";
  result.message = os.str();
  return result;
}

}  // namespace handeye::core
