#include "handeye/core/hand_eye_solver.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace handeye::core {

namespace {

using Matrix9x3d = Eigen::Matrix<double, 9, 3>;
// Bounded dynamic sizes: every solver matrix fits 12 unknowns plus a scale per segment, so
// solves never touch the heap.
constexpr int kMaxDim = 12 + kMaxSegments;
using MatB = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDim, kMaxDim>;
using VecB = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDim, 1>;
using TBasis = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, 3>;

// The translation blocks a solve reads: their total in metric mode (one scale, fixed at 1),
// each segment with its own scale otherwise.
class BlockView {
 public:
  BlockView(const KroneckerAccumulator& acc, bool metric)
      : acc_(acc), metric_(metric), total_(acc.Total()) {}
  bool metric() const { return metric_; }
  int size() const { return metric_ ? 1 : acc_.SegmentCount(); }
  SegmentBlocks at(int k) const { return metric_ ? total_ : acc_.SegmentAt(k); }
  const SegmentBlocks& total() const { return total_; }

 private:
  const KroneckerAccumulator& acc_;
  bool metric_;
  SegmentBlocks total_;
};

// vec_c([w]x) = G w.
Matrix9x3d HatVecJacobian() {
  Matrix9x3d G = Matrix9x3d::Zero();
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e(k) = 1.0;
    G.col(k) = VecC(Hat(e));
  }
  return G;
}

// Permutation with vec_c(M^T) = P vec_c(M).
Matrix9d TransposePermutation() {
  Matrix9d P = Matrix9d::Zero();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) P(3 * i + j, 3 * j + i) = 1.0;
  return P;
}

// The metric normalisation of eq. (15): scales V to unit determinant with positive sign.
double Eq15Factor(const Eigen::Matrix3d& V) {
  const double det = V.determinant();
  if (!(std::abs(det) > 0.0) || !std::isfinite(det)) return 0.0;
  return (det > 0.0 ? 1.0 : -1.0) / std::cbrt(std::abs(det));
}

// Sum of t_B t_B^T from the (t_B^T (x) I3)^T (t_B^T (x) I3) = (t_B t_B^T) (x) I3 block.
Eigen::Matrix3d CameraTranslationGram(const Matrix13d& N_X) {
  Eigen::Matrix3d S;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) S(a, b) = N_X(3 * a, 3 * b);
  return S;
}

// Sum of t_A t_B^T, read off the constant column of N_X (its rows 0..8 hold -vec(sum t_A t_B^T)).
Eigen::Matrix3d HandCameraCorrelation(const Matrix13d& N_X) {
  return -UnvecC(N_X.block<9, 1>(0, 12));
}

// Translation (and scales) given R_X: minimises sum_k [lambda_k r; t; 1]^T N_k [..] over t in
// span(t_basis) and, in unknown-scale mode, the lambda_k. Returns false when singular.
struct TranslationFit {
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  std::vector<double> scales;
  double cost = 0.0;  // sum of squared translation residuals (weighted by forgetting)
  bool scale_observable = true;
  bool ok = false;
};

TranslationFit FitTranslation(const Eigen::Matrix3d& R, const BlockView& blocks,
                              const TBasis& t_basis) {
  TranslationFit fit;
  const bool known_scale = blocks.metric();
  const Vector9d r = VecC(R);
  const int nb = static_cast<int>(t_basis.cols());
  const int K = known_scale ? 0 : blocks.size();
  const int n = nb + K;
  MatB H = MatB::Zero(n, n);
  VecB g = VecB::Zero(n);
  double c0 = 0.0;
  for (int k = 0; k < blocks.size(); ++k) {
    const SegmentBlocks seg = blocks.at(k);
    const Matrix13d& N = seg.N_X;
    const Eigen::Matrix3d N_tt = N.block<3, 3>(9, 9);
    const Eigen::Vector3d c = N.block<9, 3>(0, 9).transpose() * r;  // cross term r / t
    const double a = r.dot(N.block<9, 9>(0, 0) * r);
    const double b = r.dot(N.block<9, 1>(0, 12));
    const Eigen::Vector3d n_t1 = N.block<3, 1>(9, 12);
    H.topLeftCorner(nb, nb) += t_basis.transpose() * N_tt * t_basis;
    if (known_scale) {
      // lambda = 1: the r-terms become constants.
      g.head(nb) += t_basis.transpose() * (c + n_t1);
      c0 += a + 2.0 * b + N(12, 12);
    } else {
      H.block(0, nb + k, nb, 1) += t_basis.transpose() * c;
      H.block(nb + k, 0, 1, nb) += (t_basis.transpose() * c).transpose();
      H(nb + k, nb + k) += a;
      g.head(nb) += t_basis.transpose() * n_t1;
      g(nb + k) += b;
      c0 += N(12, 12);
    }
  }
  if (n == 0) {
    fit.cost = c0;
    fit.ok = true;
    return fit;
  }
  // Jacobi scaling makes the rank test independent of units and of the scales' magnitude.
  const VecB d = H.diagonal().cwiseMax(0.0).cwiseSqrt();
  for (int i = 0; i < n; ++i) {
    // A roundoff-level diagonal would be blown up to 1 by the scaling: treat it as zero.
    if (!(d(i) > 1e-9 * d.maxCoeff())) return fit;
  }
  const MatB Hs = d.cwiseInverse().asDiagonal() * H * d.cwiseInverse().asDiagonal();
  double min_eig = 0.0;
  double max_eig = 0.0;
  if (n == 3) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    es.computeDirect(Eigen::Matrix3d(Hs), Eigen::EigenvaluesOnly);
    min_eig = es.eigenvalues()(0);
    max_eig = es.eigenvalues()(2);
  } else {
    Eigen::SelfAdjointEigenSolver<MatB> es(Hs, Eigen::EigenvaluesOnly);
    if (es.info() == Eigen::Success) {
      min_eig = es.eigenvalues()(0);
      max_eig = es.eigenvalues()(n - 1);
    }
  }
  if (!(min_eig > 1e-12 * max_eig)) {
    fit.scale_observable = false;
    if (known_scale) return fit;
  }
  const VecB x = -(d.cwiseInverse().asDiagonal() *
                   Hs.ldlt().solve(VecB(d.cwiseInverse().asDiagonal() * g)));
  if (!x.allFinite()) return fit;
  fit.t = t_basis * x.head(nb);
  for (int k = 0; k < K; ++k) {
    fit.scales.push_back(x(nb + k));
    // Metres per camera unit is positive; a fit that says otherwise has no scale information.
    if (!(x(nb + k) > 0.0)) fit.scale_observable = false;
  }
  fit.cost = std::max(0.0, c0 + x.dot(g));  // min of x^T H x + 2 g^T x + c0 is c0 + g^T x*
  fit.ok = true;
  return fit;
}

Eigen::Vector3d SmallestEigenvector(const Eigen::Matrix3d& S) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
  return es.eigenvectors().col(0);
}

// An orthonormal basis of the plane orthogonal to the unit vector n.
Eigen::Matrix<double, 3, 2> PlaneBasis(const Eigen::Vector3d& n) {
  Eigen::Matrix<double, 3, 2> P;
  P.col(0) = n.unitOrthogonal();
  P.col(1) = n.cross(P.col(0));
  return P;
}

// The subspace t_X is solved in: all of R^3, the plane orthogonal to the free axis, or none.
TBasis TranslationBasis(const Observability& obs) {
  switch (obs.translation) {
    case TranslationObservability::kFull: return Eigen::Matrix3d::Identity();
    case TranslationObservability::kLine: return PlaneBasis(obs.free_axis);
    case TranslationObservability::kNone: break;
  }
  return TBasis(3, 0);
}

// All pairs of m stations reuse each station m - 1 times: pair-level statistics computed as
// if the pairs were independent are about m / 2 times too confident. m is estimated from the
// pair weight as if all pairs were formed (conservative for consecutive pairs).
double StationReuseFactor(double pair_weight) {
  const double stations = 0.5 * (1.0 + std::sqrt(1.0 + 8.0 * pair_weight));
  return std::max(1.0, stations / 2.0);
}

// Rotation for motions sharing one axis (paper's planar case, eqs. 16-19): R_X = R_psi(n_A) R_0
// with R_0 n_B = n_A; psi (and a scale per segment) follow linearly from the translation rows,
// in the parameters (cos psi, sin psi) of R_psi = n n^T + cos psi (I - n n^T) + sin psi [n]x.
// Fails when psi is not determined: a singular system, a standard deviation of psi above
// max_psi_std_rad (from the residual variance of the translation rows), or, with unknown
// scale, camera terms that do not pass an F test at min_camera_f. Motions that all turn about
// the same line fail: then t_A = (I - R_A) p for one point p of the line, and any rotation
// about the line maps a solution to another.
bool SingleAxisRotation(const KroneckerAccumulator& acc, const BlockView& blocks,
                        const Eigen::Vector3d& n_A, double max_psi_std_rad, double min_camera_f,
                        Eigen::Matrix3d* R_X) {
  const bool known_scale = blocks.metric();
  // The camera axis comes without a sign. With the right sign every R_psi R_0 fits the
  // rotation rows (rotations about n_A commute with R_psi); with the wrong one R_0 turns each
  // camera rotation into the opposite one, so the rotation cost at psi = 0 tells them apart.
  const Eigen::Vector3d n_B = SmallestEigenvector(blocks.total().N_Y.block<3, 3>(9, 9));
  auto rotation_cost = [&acc](const Eigen::Matrix3d& R) {
    const Vector9d r = VecC(R);
    return r.dot(acc.RotationBlock() * r);
  };
  const Eigen::Matrix3d R_plus = Eigen::Quaterniond::FromTwoVectors(n_B, n_A).toRotationMatrix();
  const Eigen::Matrix3d R_minus = Eigen::Quaterniond::FromTwoVectors(-n_B, n_A).toRotationMatrix();
  const Eigen::Matrix3d R_0 = rotation_cost(R_plus) <= rotation_cost(R_minus) ? R_plus : R_minus;
  // vec_c(R_psi R_0) = (R_0^T (x) I3) vec_c(R_psi).
  Matrix9d L = Matrix9d::Zero();
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) L.block<3, 3>(3 * a, 3 * b) = R_0(b, a) * Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d nn = n_A * n_A.transpose();
  const Vector9d a0 = L * VecC(nn);
  const Vector9d a1 = L * VecC(Eigen::Matrix3d::Identity() - nn);
  const Vector9d a2 = L * VecC(Hat(n_A));
  // t restricted to the plane orthogonal to n_A (its axial part is unobservable).
  const Eigen::Matrix<double, 3, 2> P = PlaneBasis(n_A);
  // Unknowns: metric [c, s, t(2)]; unknown scale [per segment (alpha, beta, gamma) =
  // lambda (1, c, s)], then t(2).
  const int K = known_scale ? 0 : blocks.size();
  const int n = known_scale ? 4 : 3 * K + 2;
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
  double c0 = 0.0;  // the cost at q = 0
  for (int k = 0; k < blocks.size(); ++k) {
    const SegmentBlocks seg = blocks.at(k);
    const Matrix13d& N = seg.N_X;
    // z = G q + z0 with z = [vecR-part; t; 1].
    Eigen::Matrix<double, 13, Eigen::Dynamic> G = Eigen::Matrix<double, 13, Eigen::Dynamic>::Zero(13, n);
    Eigen::Matrix<double, 13, 1> z0 = Eigen::Matrix<double, 13, 1>::Zero();
    z0(12) = 1.0;
    if (known_scale) {
      G.block<9, 1>(0, 0) = a1;
      G.block<9, 1>(0, 1) = a2;
      G.block<3, 2>(9, 2) = P;
      z0.head<9>() = a0;
    } else {
      G.block<9, 1>(0, 3 * k) = a0;
      G.block<9, 1>(0, 3 * k + 1) = a1;
      G.block<9, 1>(0, 3 * k + 2) = a2;
      G.block<3, 2>(9, 3 * K) = P;
    }
    H += G.transpose() * N * G;
    g += G.transpose() * N * z0;
    c0 += z0.dot(N * z0);
  }
  if (!known_scale) {
    // alpha_k = lambda_k multiplies only the axial part of R_X u_B: truly planar motion
    // leaves it undetermined. A tiny ridge pins it there without touching it otherwise
    // (lambda is re-solved with R_X fixed afterwards).
    const double ridge = 1e-9 * H.diagonal().maxCoeff();
    for (int k = 0; k < K; ++k) H(3 * k, 3 * k) += ridge;
  }
  Eigen::VectorXd d = H.diagonal().cwiseMax(0.0).cwiseSqrt();
  if (!(d.minCoeff() > 1e-9 * d.maxCoeff())) return false;
  const Eigen::MatrixXd Hs = d.cwiseInverse().asDiagonal() * H * d.cwiseInverse().asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Hs);
  if (es.info() != Eigen::Success || !(es.eigenvalues()(0) > 1e-10 * es.eigenvalues()(n - 1))) {
    return false;
  }
  const Eigen::VectorXd q = -(d.cwiseInverse().asDiagonal() *
                              Hs.ldlt().solve(d.cwiseInverse().asDiagonal() * g));
  double c = 0.0;
  double s = 0.0;
  if (known_scale) {
    c = q(0);
    s = q(1);
  } else {
    // (beta, gamma) = lambda (cos psi, sin psi) with lambda > 0: their sum keeps psi.
    for (int k = 0; k < K; ++k) {
      c += q(3 * k + 1);
      s += q(3 * k + 2);
    }
  }
  if (!(std::hypot(c, s) > 0.0)) return false;
  // Variance of psi = atan2(s, c): residual variance per translation row (three rows a pair)
  // times J H^-1 J^T, J the gradient of psi in q, inflated for the reuse of stations.
  const double cost = std::max(0.0, c0 + g.dot(q));  // minimum of q'Hq + 2 g'q + c0
  const double dof = std::max(1.0, 3.0 * acc.Weight() - n);
  Eigen::VectorXd J = Eigen::VectorXd::Zero(n);
  const double r2 = c * c + s * s;
  for (int k = 0; k < (known_scale ? 1 : K); ++k) {
    const int ic = known_scale ? 0 : 3 * k + 1;
    J(ic) = -s / r2;
    J(ic + 1) = c / r2;
  }
  const Eigen::VectorXd Js = d.cwiseInverse().asDiagonal() * J;
  const double psi_var = StationReuseFactor(acc.Weight()) * cost / dof * Js.dot(Hs.ldlt().solve(Js));
  if (!(psi_var <= max_psi_std_rad * max_psi_std_rad)) return false;
  if (!known_scale) {
    // Unknown scale: the rows are homogeneous in (lambda R_X, t) but for the hand translations,
    // so lambda = 0 with t alone absorbing t_A is always a candidate (and fits exactly when all
    // motions turn about one line). The camera terms must reduce the cost significantly: an
    // F test of the 3K camera parameters against the residual variance. The reduction must
    // also be above the round-off of the normal equations (relative 1e-9 of the cost at 0).
    const Eigen::Matrix2d H_tt = H.block<2, 2>(3 * K, 3 * K);
    const Eigen::Vector2d g_t = g.segment<2>(3 * K);
    const double cost_without_camera = c0 - g_t.dot(H_tt.ldlt().solve(g_t));
    const double reduction = cost_without_camera - cost;
    if (!(reduction > 1e-9 * c0)) return false;
    const double f = (reduction / (3.0 * K)) / std::max(cost / dof, 1e-300);
    if (!(f >= min_camera_f)) return false;
  }
  const double psi = std::atan2(s, c);
  *R_X = ExpSO3(psi * n_A) * R_0;
  return true;
}

// Homogeneous joint solution in the paper's orientation (eq. 21): smallest eigenvector of the
// weighted rotation and translation rows over [vec(R_Y); t_Y; lambda_1..K] (lambda = 1 in
// metric mode is one more unknown, fixed afterwards by eq. 15's normalisation).
bool JointRotation(const KroneckerAccumulator& acc, const BlockView& blocks, double w_t,
                   Eigen::Matrix3d* R_X) {
  const int K = blocks.size();
  const int n = 12 + K;
  MatB S = MatB::Zero(n, n);
  const Matrix9d P = TransposePermutation();
  S.topLeftCorner<9, 9>() = P * acc.RotationBlock() * P;
  for (int k = 0; k < K; ++k) {
    const SegmentBlocks seg = blocks.at(k);
    const Matrix13d& N = seg.N_Y;
    S.topLeftCorner<12, 12>() += w_t * N.topLeftCorner<12, 12>();
    S.block<12, 1>(0, 12 + k) += w_t * N.block<12, 1>(0, 12);
    S.block<1, 12>(12 + k, 0) += w_t * N.block<1, 12>(12, 0);
    S(12 + k, 12 + k) += w_t * N(12, 12);
  }
  // Measure t_Y in units of the weighting length L = 1 / sqrt(w_t): every row and column is
  // then dimensionless, so the unit-norm constraint of the eigenvector, like the weighting,
  // does not depend on the length unit.
  const double L = 1.0 / std::sqrt(w_t);
  S.block(9, 0, 3, n) *= L;
  S.block(0, 9, n, 3) *= L;
  // Likewise each lambda_k, whose column -t_B is in camera units: measure it against the RMS
  // camera translation of its block, so that the camera unit does not matter either.
  for (int k = 0; k < K; ++k) {
    const SegmentBlocks seg = blocks.at(k);
    const double rms_b = std::sqrt(seg.N_Y(12, 12) / std::max(seg.weight, 1e-300));
    if (rms_b > 0.0) {
      const double f = L / rms_b;
      S.row(12 + k) *= f;
      S.col(12 + k) *= f;
    }
  }
  Eigen::SelfAdjointEigenSolver<MatB> es(S);
  if (es.info() != Eigen::Success) return false;
  const Vector9d v = es.eigenvectors().col(0).head<9>();
  const Eigen::Matrix3d V = UnvecC(v);
  const double f = Eq15Factor(V);
  if (f == 0.0) return false;
  *R_X = ProjectToSO3(f * V).transpose();
  return true;
}

// Translation-row weight of the joint solution, 1/m^2: the option, or 1 / mean |t_A|^2.
double JointTranslationWeight(const SolverOptions& options, double W, double hand_t2) {
  if (options.translation_weight > 0.0) return options.translation_weight;
  return hand_t2 > 0.0 ? W / hand_t2 : 1.0;
}

// The joint cost over SO(3) x R^3 in metric mode: sum of rotation rows^2 + w_t translation
// rows^2, z^T H z with z = [vec(R); t; 1]. The eigen solution treats vec(R) as nine free
// numbers and projects afterwards; a few Gauss-Newton steps on R Exp(omega), t + v from there
// minimise the same quadratic over rotations. O(1): it reads only the accumulated blocks.
void RefineJointOnSO3(const KroneckerAccumulator& acc, const SegmentBlocks& total, double w_t,
                      Eigen::Matrix3d* R_X) {
  Matrix13d H = w_t * total.N_X;
  H.topLeftCorner<9, 9>() += acc.RotationBlock();
  const Matrix9x3d G = HatVecJacobian();
  Eigen::Matrix3d R = *R_X;
  // t minimising the quadratic given R.
  auto best_t = [&H](const Vector9d& r) -> Eigen::Vector3d {
    return -H.block<3, 3>(9, 9).ldlt().solve(H.block<3, 9>(9, 0) * r + H.block<3, 1>(9, 12));
  };
  for (int iteration = 0; iteration < 3; ++iteration) {
    Eigen::Matrix<double, 13, 1> z;
    z << VecC(R), best_t(VecC(R)), 1.0;
    Eigen::Matrix<double, 13, 6> E = Eigen::Matrix<double, 13, 6>::Zero();
    Matrix9d IkronR = Matrix9d::Zero();
    for (int b = 0; b < 3; ++b) IkronR.block<3, 3>(3 * b, 3 * b) = R;
    E.block<9, 3>(0, 0) = IkronR * G;
    E.block<3, 3>(9, 3).setIdentity();
    const Matrix6d A = E.transpose() * H * E;
    const Vector6d step = -A.ldlt().solve(E.transpose() * H * z);
    if (!step.allFinite()) return;
    R = R * ExpSO3(step.head<3>());
    if (step.head<3>().norm() < 1e-9) break;
  }
  *R_X = ProjectToSO3(R);
}

// Pure translations are only evidence when the camera translations follow the hand's:
// t_A = lambda R t_B with R by orthogonal Procrustes on sum t_A t_B^T and the best lambda
// (free, so the test is the same with known or unknown scale). An F test of the four
// parameters against the residual variance, deflated for the reuse of stations, tells a
// real translation from noise around a robot that did not move.
bool TranslationsSignificant(const SegmentBlocks& total, double W, double min_f) {
  const double hand_t2 = total.N_X(12, 12);
  const double camera_t2 = CameraTranslationGram(total.N_X).trace();
  if (!(hand_t2 > 0.0) || !(camera_t2 > 0.0)) return false;
  const Eigen::Matrix3d M = HandCameraCorrelation(total.N_X);
  const double correlation = (ProjectToSO3(M).transpose() * M).trace();
  const double explained = correlation > 0.0 ? correlation * correlation / camera_t2 : 0.0;
  const double cost = std::max(hand_t2 - explained, 1e-300 * hand_t2);
  const double dof = std::max(1.0, 3.0 * W - 4.0);
  const double f = (explained / 4.0) / (cost / dof) / StationReuseFactor(W);
  return f >= min_f;
}

// Pure rotations: the hand translations are not significant against the residual of the
// translation rows at R_X (a ratio of RMS values, free of the length unit). Exact data have
// residuals at rounding level, relative to the lever-arm terms (I - R_A) t_X.
bool IsPureRotation(const Eigen::Matrix3d& R_X, const BlockView& blocks, double hand_t2,
                    const SolverOptions& options) {
  const TranslationFit fit = FitTranslation(R_X, blocks, Eigen::Matrix3d::Identity());
  if (!fit.ok) return true;
  constexpr double kRounding2 = 1e-24;
  const double lever2 = fit.t.dot(blocks.total().N_X.block<3, 3>(9, 9) * fit.t);
  const double snr2 = options.pure_rotation_translation_snr * options.pure_rotation_translation_snr;
  return hand_t2 <= snr2 * fit.cost + kRounding2 * lever2;
}

double EquivalentAngle(double eigenvalue) { return std::sqrt(std::max(eigenvalue, 0.0) / 4.0); }

}  // namespace

void SolverOptions::Validate() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("solver.") + name + " must be > 0, got " +
                                  std::to_string(v));
    }
  };
  if (!(translation_weight >= 0.0) || !std::isfinite(translation_weight)) {
    throw std::invalid_argument("solver.translation_weight must be >= 0 (0 = automatic), got " +
                                std::to_string(translation_weight));
  }
  positive(min_rotation_rad, "min_rotation_rad");
  positive(rotation_snr, "rotation_snr");
  positive(min_axis_spread_rad, "min_axis_spread_rad");
  positive(axis_snr, "axis_snr");
  positive(min_translation_spread, "min_translation_spread");
  positive(min_translation_f, "min_translation_f");
  positive(pure_rotation_translation_snr, "pure_rotation_translation_snr");
  positive(single_axis_max_angle_std_rad, "single_axis_max_angle_std_rad");
  positive(max_rotation_residual_rad, "max_rotation_residual_rad");
  positive(single_axis_min_camera_f, "single_axis_min_camera_f");
}

void UpdateDiagnostics(const KroneckerAccumulator& acc, const SolverOptions& options,
                       HandEyeSolution* solution) {
  HandEyeSolution& sol = *solution;
  const Observability& obs = sol.observability;
  Conditioning& cond = sol.conditioning;
  cond.unobservable.clear();
  sol.covariance.setZero();
  const double W = acc.Weight();
  if (!(W > 0.0)) return;
  const BlockView blocks(acc, options.known_scale);
  const Eigen::Matrix3d R_X = sol.X.linear();
  const double hand_t2 = blocks.total().N_X(12, 12);
  // Scale of block k: 1 in metric mode, and where the solution carries none.
  const bool has_scales = !options.known_scale && static_cast<int>(sol.scales.size()) == blocks.size();
  auto scale = [&](int k) { return has_scales ? sol.scales[static_cast<size_t>(k)] : 1.0; };
  double translation_cost = 0.0;
  for (int k = 0; k < blocks.size(); ++k) {
    Eigen::Matrix<double, 13, 1> z;
    z << scale(k) * VecC(R_X), sol.X.translation(), 1.0;
    translation_cost += std::max(0.0, z.dot(blocks.at(k).N_X * z));
  }

  // Residuals (per pair, forgetting-weighted RMS).
  const Vector9d r = VecC(R_X);
  const double rot_sq = std::max(0.0, r.dot(acc.RotationBlock() * r)) / W;
  sol.residuals.rotation_deg_rms =
      2.0 * std::asin(std::min(1.0, std::sqrt(rot_sq / 8.0))) * 180.0 / M_PI;
  sol.residuals.translation_m_rms = std::sqrt(translation_cost / W);

  // --- Covariance of X Exp(d) on the observable subspace.
  const Matrix9x3d G = HatVecJacobian();
  Matrix9d IkronR = Matrix9d::Zero();
  for (int b = 0; b < 3; ++b) IkronR.block<3, 3>(3 * b, 3 * b) = R_X;
  const Matrix9x3d D_r = IkronR * G;  // d vec(R Exp(w)) / dw
  const int K = options.known_scale ? 0 : blocks.size();
  const int np = 6 + K;
  // A pair's rotation residual R_X - R_A R_X R_B^T is, to first order, a rotation error: three
  // degrees of freedom in its nine rows, with |E|_F^2 = 2 |delta|^2 spread over them.
  const double dof_r = std::max(1.0, 3.0 * W - 3.0);
  const double dof_t = std::max(1.0, 3.0 * W - 3.0 - K);
  const double var_r = std::max(rot_sq * W / dof_r, 1e-300);
  const double var_t = std::max(translation_cost / dof_t, 1e-300);
  // Information of the rotation rows (on omega) and of the translation rows (on all).
  MatB info_r = MatB::Zero(np, np);
  info_r.topLeftCorner<3, 3>() = D_r.transpose() * acc.RotationBlock() * D_r / var_r;
  MatB info_t = MatB::Zero(np, np);
  for (int k = 0; k < blocks.size(); ++k) {
    const double lambda = scale(k);
    MatB E = MatB::Zero(12, np);
    E.block<9, 3>(0, 0) = lambda * D_r;
    E.block<3, 3>(9, 3) = R_X;
    if (!options.known_scale) E.block<9, 1>(0, 6 + k) = r;
    info_t += E.transpose() * blocks.at(k).N_X.topLeftCorner<12, 12>() * E / var_t;
  }
  // Observable subspace of the translation-like parameters (v, scales): all but the
  // directions Table 1 says are free.
  const int nv = np - 3;
  MatB basis = MatB::Identity(nv, nv);
  if (obs.translation != TranslationObservability::kFull) {
    const int n_free = obs.translation == TranslationObservability::kLine ? 1 : 3;
    MatB free = MatB::Zero(nv, n_free);
    if (n_free == 1) {
      free.block<3, 1>(0, 0) = R_X.transpose() * obs.free_axis;  // v is in the camera frame
    } else {
      free.block<3, 3>(0, 0) = Eigen::Matrix3d::Identity();
    }
    for (int c = 0; c < n_free; ++c) {
      Vector6d u = Vector6d::Zero();
      u.tail<3>() = free.block<3, 1>(0, c).normalized();
      cond.unobservable.push_back(u);
    }
    Eigen::JacobiSVD<MatB> svd(free, Eigen::ComputeFullU);
    basis = svd.matrixU().rightCols(nv - n_free);
  }
  MatB T = MatB::Zero(np, 3 + basis.cols());
  T.topLeftCorner<3, 3>().setIdentity();
  T.bottomRightCorner(nv, basis.cols()) = basis;
  const MatB Ir = T.transpose() * info_r * T;
  const MatB It = T.transpose() * info_t * T;
  // omega's covariance: two-step takes it from the rotation rows alone; the joint solution
  // minimises rotation rows + w_t translation rows, whose sandwich covariance is
  // H^-1 (I_r + w_t^2 var_t^2 I_t ...) H^-1 written in information form below. Then the
  // translation-like parameters p minimise the translation rows given omega, so
  // dp = -I_pp^-1 I_pw domega + noise, for both methods.
  MatB cov;
  const int m = static_cast<int>(T.cols()) - 3;
  const Eigen::Matrix3d Ir_w = Ir.topLeftCorner<3, 3>();
  Eigen::Matrix3d Sw = Eigen::Matrix3d::Zero();
  bool ok_w = false;
  if (obs.motion_case == MotionCase::kSingleAxis ||
      obs.motion_case == MotionCase::kPureTranslation) {
    // The rotation about the common axis (all of it, without rotation) comes from the
    // translation rows: both row sets inform omega, whichever method ran.
    Eigen::FullPivLU<MatB> lu(MatB(Ir + It));
    if (lu.isInvertible()) {
      Sw = lu.inverse().topLeftCorner<3, 3>();
      ok_w = true;
    }
  } else if (options.method == LinearMethod::kJoint) {
    // Unscaled normal matrices A = I * var; the estimator's Hessian is A_r + w A_t.
    const double w = sol.translation_weight > 0.0 ? sol.translation_weight
                                                  : JointTranslationWeight(options, W, hand_t2);
    const MatB A_r = Ir * var_r;
    const MatB A_t = It * var_t;
    const MatB H = A_r + w * A_t;
    Eigen::FullPivLU<MatB> lu(H);
    if (lu.isInvertible()) {
      const MatB H_inv = lu.inverse();
      const MatB C = H_inv * (var_r * A_r + w * w * var_t * A_t) * H_inv;
      Sw = C.topLeftCorner<3, 3>();
      ok_w = true;
    }
  } else if (Ir_w.determinant() > 0.0) {
    Sw = Ir_w.inverse();
    ok_w = true;
  }
  const MatB Ipp = It.bottomRightCorner(m, m);
  const MatB Ipw = It.bottomLeftCorner(m, 3);
  if (ok_w && (m == 0 || Ipp.determinant() > 0.0)) {
    cov = MatB::Zero(3 + m, 3 + m);
    cov.topLeftCorner<3, 3>() = Sw;
    if (m > 0) {
      const MatB Ipp_inv = Ipp.inverse();
      const MatB J = -Ipp_inv * Ipw;
      cov.bottomLeftCorner(m, 3) = J * Sw;
      cov.topRightCorner(3, m) = (J * Sw).transpose();
      cov.bottomRightCorner(m, m) = J * Sw * J.transpose() + Ipp_inv;
    }
  }
  if (cov.size() > 0) {
    const MatB full = T * cov * T.transpose();
    sol.covariance = full.topLeftCorner<6, 6>();
  }

}

HandEyeSolution SolveHandEye(const KroneckerAccumulator& acc, const SolverOptions& options) {
  HandEyeSolution sol;
  sol.method = options.method;
  sol.pair_weight = acc.Weight();
  const double W = acc.Weight();
  if (!(W > 0.0)) {
    sol.message = "no motion pairs";
    return sol;
  }
  const BlockView blocks(acc, options.known_scale);
  const SegmentBlocks& total = blocks.total();

  // --- Spectra and the Table 1 classification.
  Eigen::SelfAdjointEigenSolver<Matrix9d> rot_es(acc.RotationBlock() / W);
  const Vector9d e = rot_es.eigenvalues().cwiseMax(0.0);
  Conditioning& cond = sol.conditioning;
  cond.rotation_eigenvalues = e;
  cond.rotation_gap = e(1) - e(0);
  cond.rotation_excitation_rad = EquivalentAngle(e(8));
  cond.axis_spread_rad = EquivalentAngle(e(1));
  const Eigen::Matrix3d G_A = total.N_X.block<3, 3>(9, 9) / W;  // sum (I - R_A)^T (I - R_A)
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> t_es(G_A);
  cond.translation_eigenvalues = t_es.eigenvalues();

  // The noise floor is e0 (the null vector's eigenvalue), kept above roundoff of e8. The
  // axis test needs a larger margin with few pairs, where the three noise eigenvalues of a
  // one-axis spectrum scatter more.
  const double floor = std::max(e(0), 1e-12 * e(8));
  const bool has_rotation = cond.rotation_excitation_rad >= options.min_rotation_rad &&
                            e(8) >= options.rotation_snr * floor;
  const double axis_snr = options.axis_snr * (1.0 + 30.0 / W);
  const bool multi_axis = has_rotation && cond.axis_spread_rad >= options.min_axis_spread_rad &&
                          e(1) >= axis_snr * floor;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> tb_es(CameraTranslationGram(total.N_X));
  const Eigen::Vector3d tb = tb_es.eigenvalues();
  const bool translation_spread = tb(2) > 0.0 && tb(1) >= options.min_translation_spread * tb(2);
  const double hand_t2 = total.N_X(12, 12);

  Observability& obs = sol.observability;
  // A rotation that fits no X: for the null vector v = vec_c(R_X) / sqrt(3), each pair
  // contributes |R_X - R_A R_X R_B^T|^2 / 3 ~ 2 |delta|^2 / 3 for a residual rotation delta,
  // so e0 = 2 delta_rms^2 / 3. Large means the motions are inconsistent, which no motion
  // class of Table 1 explains (and whose huge noise floor would hide the rotations).
  const double rotation_residual_rms_rad = std::sqrt(1.5 * e(0));
  if (rotation_residual_rms_rad > options.max_rotation_residual_rad) {
    sol.message = "inconsistent motions: no rotation fits them (RMS residual " +
                  std::to_string(rotation_residual_rms_rad * 180.0 / M_PI) +
                  " deg): wrong setup, inverted or mismatched poses, or a time offset?";
    return sol;
  }
  Eigen::Matrix3d R_X = Eigen::Matrix3d::Identity();
  if (multi_axis) {
    // Pure rotations decouple (paper §3.2): the rotation rows alone give R_X, and the joint
    // system would have a second null vector (t_A = 0 leaves vec(R) out of the translation
    // rows), so both methods take the two-step rotation there.
    const Eigen::Matrix3d V = UnvecC(rot_es.eigenvectors().col(0));
    const double f = Eq15Factor(V);
    bool ok = f != 0.0;
    if (ok) R_X = ProjectToSO3(f * V);
    const bool pure_rotation = ok && IsPureRotation(R_X, blocks, hand_t2, options);
    obs.motion_case = pure_rotation ? MotionCase::kPureRotation : MotionCase::kGeneral;
    obs.rotation = true;
    obs.translation = TranslationObservability::kFull;
    if (ok && options.method == LinearMethod::kJoint && !pure_rotation) {
      double w_t = JointTranslationWeight(options, W, hand_t2);
      if (options.known_scale) {
        // Metric: minimise the joint quadratic over SO(3) x R^3 from the two-step rotation.
        RefineJointOnSO3(acc, total, w_t, &R_X);
      } else {
        ok = JointRotation(acc, blocks, w_t, &R_X);
      }
      if (ok && options.translation_weight == 0.0) {
        // Second pass with the maximum-likelihood weight: the ratio of the two row sets'
        // residual variances at the first solution (per pair, a rotation residual spreads
        // 2 |delta|^2 over three dimensions, a translation residual sigma_t^2 over three), so
        // w_t = rotation cost / translation cost. Still free of the length unit.
        const TranslationFit first = FitTranslation(R_X, blocks, Eigen::Matrix3d::Identity());
        const Vector9d r = VecC(R_X);
        const double rot_cost = r.dot(acc.RotationBlock() * r);
        if (first.ok && first.cost > 0.0 && rot_cost > 0.0) {
          Eigen::Matrix3d R_second = R_X;
          if (options.known_scale) {
            RefineJointOnSO3(acc, total, rot_cost / first.cost, &R_second);
            w_t = rot_cost / first.cost;
            R_X = R_second;
          } else if (JointRotation(acc, blocks, rot_cost / first.cost, &R_second)) {
            w_t = rot_cost / first.cost;
            R_X = R_second;
          }
        }
      }
      sol.translation_weight = w_t;
    }
    if (!ok) {
      sol.message = "rotation null vector is degenerate (det = 0)";
      return sol;
    }
  } else if (has_rotation) {
    obs.motion_case = MotionCase::kSingleAxis;
    const Eigen::Vector3d n_A = t_es.eigenvectors().col(0);
    if (!SingleAxisRotation(acc, blocks, n_A, options.single_axis_max_angle_std_rad,
                            options.single_axis_min_camera_f, &R_X)) {
      // Still the single-axis case, but R_X is known only up to a rotation about the axis.
      obs.free_axis = n_A;
      sol.message = "rotations share one axis and the translations do not fix the rotation "
                    "about it (motions about one line?): X not determined";
      return sol;
    }
    obs.rotation = true;
    obs.translation = TranslationObservability::kLine;
    obs.free_axis = n_A;
  } else if (translation_spread && TranslationsSignificant(total, W, options.min_translation_f)) {
    obs.motion_case = MotionCase::kPureTranslation;
    obs.rotation = true;
    obs.translation = TranslationObservability::kNone;
    R_X = ProjectToSO3(HandCameraCorrelation(total.N_X));
  } else {
    obs.motion_case = MotionCase::kInsufficient;
    sol.message = has_rotation ? "insufficient motion"
                               : translation_spread
                                     ? "too little motion: no rotation, and the camera "
                                       "translations do not follow the hand's (not significant "
                                       "against the noise)"
                                     : "too little motion: no rotation, and translations along "
                                       "fewer than two directions";
    return sol;
  }

  // --- Translation and scales given R_X.
  const TranslationFit fit = FitTranslation(R_X, blocks, TranslationBasis(obs));
  if (!fit.ok) {
    sol.message = "translation normal equations are singular";
    obs.translation = TranslationObservability::kNone;
    return sol;
  }
  obs.scale = options.known_scale || fit.scale_observable;
  if (!options.known_scale && obs.motion_case == MotionCase::kPureRotation) {
    // Without hand translation nothing metric enters: lambda R_X u_B + (I - R_A) t_X = 0 is
    // homogeneous in (t_X, lambda), so neither is determined.
    obs.scale = false;
  }
  if (!obs.scale) obs.translation = TranslationObservability::kNone;
  sol.X.linear() = R_X;
  sol.X.translation() = fit.t;
  if (!obs.scale) {
    sol.X.translation().setZero();
  } else if (!options.known_scale) {
    sol.scales = fit.scales;
    for (int k = 0; k < acc.SegmentCount(); ++k) sol.scale_segments.push_back(acc.SegmentAt(k).segment);
  }

  UpdateDiagnostics(acc, options, &sol);

  sol.status = obs.translation == TranslationObservability::kFull && obs.scale
                   ? HandEyeSolution::Status::kFull
                   : HandEyeSolution::Status::kPartial;
  switch (obs.motion_case) {
    case MotionCase::kGeneral: sol.message = "general motion: rotation and translation determined"; break;
    case MotionCase::kPureRotation: sol.message = "pure rotations: decoupled full solution"; break;
    case MotionCase::kSingleAxis: sol.message = "rotations about one axis: translation known up to a line along the free axis"; break;
    case MotionCase::kPureTranslation: sol.message = "pure translations: rotation only"; break;
    case MotionCase::kInsufficient: break;
  }
  if (!obs.scale) sol.message += "; scale not determined";
  return sol;
}

HandEyeSolution SolveHandEyeWarm(const KroneckerAccumulator& acc, const SolverOptions& options,
                                 const HandEyeSolution& previous) {
  HandEyeSolution sol = previous;
  const double W = acc.Weight();
  if (!(W > 0.0) || !previous.usable()) return SolveHandEye(acc, options);
  Eigen::Matrix3d R_X = previous.X.linear();
  if (previous.observability.motion_case == MotionCase::kGeneral ||
      previous.observability.motion_case == MotionCase::kPureRotation) {
    // Each step of inverse iteration shrinks the error of the null vector by the ratio
    // e0 / e1 of the two smallest eigenvalues, which a good gap makes small; two steps reuse
    // one factorisation. The shift keeps the factorisation regular when the data are exact.
    Matrix9d Q = acc.RotationBlock() / W;
    Q.diagonal().array() += 1e-14 * Q.trace();
    const Eigen::LLT<Matrix9d> llt(Q);
    Vector9d v = llt.solve(VecC(R_X));
    v = llt.solve(v / v.norm());
    const Eigen::Matrix3d V = UnvecC(v);
    const double f = Eq15Factor(V);
    if (f == 0.0) return SolveHandEye(acc, options);
    // Polar factor by Newton's iteration X <- (X + X^-T) / 2: quadratic, a few steps suffice.
    Eigen::Matrix3d Y = f * V;
    for (int i = 0; i < 4; ++i) Y = 0.5 * (Y + Y.inverse().transpose());
    R_X = Y;
  }
  const TBasis t_basis = TranslationBasis(previous.observability);
  const TranslationFit fit = FitTranslation(R_X, BlockView(acc, options.known_scale), t_basis);
  if (!fit.ok) return SolveHandEye(acc, options);
  sol.X.linear() = R_X;
  sol.X.translation() = fit.t;
  sol.scales = fit.scales;
  sol.pair_weight = W;
  sol.method = LinearMethod::kTwoStep;  // the null vector of the rotation block, refined
  return sol;
}

const char* ToString(MotionCase c) {
  switch (c) {
    case MotionCase::kInsufficient: return "insufficient";
    case MotionCase::kPureTranslation: return "pure-translation";
    case MotionCase::kSingleAxis: return "single-axis";
    case MotionCase::kPureRotation: return "pure-rotation";
    case MotionCase::kGeneral: return "general";
  }
  return "unknown";
}

const char* ToString(TranslationObservability t) {
  switch (t) {
    case TranslationObservability::kNone: return "none";
    case TranslationObservability::kLine: return "line";
    case TranslationObservability::kFull: return "full";
  }
  return "unknown";
}

const char* ToString(HandEyeSolution::Status s) {
  switch (s) {
    case HandEyeSolution::Status::kFull: return "full";
    case HandEyeSolution::Status::kPartial: return "partial";
    case HandEyeSolution::Status::kInsufficient: return "insufficient";
  }
  return "unknown";
}

const char* ToString(LinearMethod m) {
  switch (m) {
    case LinearMethod::kTwoStep: return "two-step";
    case LinearMethod::kJoint: return "joint";
  }
  return "unknown";
}

}  // namespace handeye::core
