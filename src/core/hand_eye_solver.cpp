#include "handeye/core/hand_eye_solver.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>

#include "table1.h"

namespace handeye::core {

namespace {

using Matrix9x3d = Eigen::Matrix<double, 9, 3>;
// Bounded dynamic sizes: every solver matrix fits the largest system, the single-axis one with
// three unknowns per segment and two for t (the joint one has 12 plus one per segment), so
// solves never touch the heap.
constexpr int kMaxDim = 3 * kMaxSegments + 2;
using MatB = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDim, kMaxDim>;
using VecB = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDim, 1>;
using TBasis = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, 3>;

// Compile time: GCC's front end slows down much faster than linearly with the number of
// distinct Eigen instantiations in a file (each adds type variants of double, which it searches
// linearly). So the decompositions here run on MatB, which for these sizes does the same
// arithmetic as the fixed sizes: every solution, covariance and classification came out bit for
// bit the same over 7168 synthetic cases (all motion families, 1 to 16 segments) when the fixed
// sizes were replaced. Only SelfAdjointEigenSolver<Matrix3d> stays, its 3x3 case being special.

// A x = b for symmetric A, by LDLT.
template <typename Rhs>
Rhs SolveSymmetric(const MatB& A, const Rhs& b) {
  return Eigen::LDLT<MatB>(A).solve(b);
}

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
  const Eigen::Matrix3d R_plus = RotationBetween(n_B, n_A);
  const Eigen::Matrix3d R_minus = RotationBetween(-n_B, n_A);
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
  MatB H = MatB::Zero(n, n);
  VecB g = VecB::Zero(n);
  double c0 = 0.0;  // the cost at q = 0
  for (int k = 0; k < blocks.size(); ++k) {
    const SegmentBlocks seg = blocks.at(k);
    const Matrix13d& N = seg.N_X;
    // z = G q + z0 with z = [vecR-part; t; 1].
    MatB G = MatB::Zero(13, n);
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
  const VecB d = H.diagonal().cwiseMax(0.0).cwiseSqrt();
  for (int i = 0; i < n; ++i) {  // as in FitTranslation (d.minCoeff() here: a false warning)
    if (!(d(i) > 1e-9 * d.maxCoeff())) return false;
  }
  const MatB Hs = d.cwiseInverse().asDiagonal() * H * d.cwiseInverse().asDiagonal();
  Eigen::SelfAdjointEigenSolver<MatB> es(Hs);
  if (es.info() != Eigen::Success || !(es.eigenvalues()(0) > 1e-10 * es.eigenvalues()(n - 1))) {
    return false;
  }
  const Eigen::LDLT<MatB> Hs_ldlt(Hs);
  const VecB gs = d.cwiseInverse().asDiagonal() * g;
  const VecB q = -(d.cwiseInverse().asDiagonal() * Hs_ldlt.solve(gs));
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
  VecB J = VecB::Zero(n);
  const double r2 = c * c + s * s;
  for (int k = 0; k < (known_scale ? 1 : K); ++k) {
    const int ic = known_scale ? 0 : 3 * k + 1;
    J(ic) = -s / r2;
    J(ic + 1) = c / r2;
  }
  const VecB Js = d.cwiseInverse().asDiagonal() * J;
  const double psi_var = StationReuseFactor(acc.Weight()) * cost / dof * Js.dot(Hs_ldlt.solve(Js));
  if (!(psi_var <= max_psi_std_rad * max_psi_std_rad)) return false;
  if (!known_scale) {
    // Unknown scale: the rows are homogeneous in (lambda R_X, t) but for the hand translations,
    // so lambda = 0 with t alone absorbing t_A is always a candidate (and fits exactly when all
    // motions turn about one line). The camera terms must reduce the cost significantly: an
    // F test of the 3K camera parameters against the residual variance. The reduction must
    // also be above the round-off of the normal equations (relative 1e-9 of the cost at 0).
    const Eigen::Matrix2d H_tt = H.block<2, 2>(3 * K, 3 * K);
    const Eigen::Vector2d g_t = g.segment<2>(3 * K);
    const double cost_without_camera = c0 - g_t.dot(SolveSymmetric(H_tt, g_t));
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
    const Eigen::Vector3d rhs = H.block<3, 9>(9, 0) * r + H.block<3, 1>(9, 12);
    return -SolveSymmetric(H.block<3, 3>(9, 9), rhs);
  };
  for (int iteration = 0; iteration < 3; ++iteration) {
    Eigen::Matrix<double, 13, 1> z;
    z << VecC(R), best_t(VecC(R)), 1.0;
    Eigen::Matrix<double, 13, 6> E = Eigen::Matrix<double, 13, 6>::Zero();
    Matrix9d IkronR = Matrix9d::Zero();
    for (int b = 0; b < 3; ++b) IkronR.block<3, 3>(3 * b, 3 * b) = R;
    E.block<9, 3>(0, 0) = IkronR * G;
    E.block<3, 3>(9, 3).setIdentity();
    const Eigen::Matrix<double, 6, 13> EtH = E.transpose() * H;
    const Matrix6d A = EtH * E;
    const Vector6d rhs = EtH * z;
    const Vector6d step = -SolveSymmetric(A, rhs);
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

// --- SolveHandEye's steps -----------------------------------------------------------------

// Observability promised by a row of Table 1: general motion and pure rotation determine R_X
// and t_X; one axis R_X and t_X up to t_perp + alpha n, n = axis; pure translation R_X only;
// insufficient nothing. The scale is the translation step's to decide.
Observability RowDetermines(MotionCase motion_case, const Eigen::Vector3d& axis) {
  Observability obs;
  obs.motion_case = motion_case;
  switch (motion_case) {
    case MotionCase::kGeneral:
    case MotionCase::kPureRotation:
      obs.rotation = true;
      obs.translation = TranslationObservability::kFull;
      break;
    case MotionCase::kSingleAxis:
      obs.rotation = true;
      obs.translation = TranslationObservability::kLine;
      obs.free_axis = axis;
      break;
    case MotionCase::kPureTranslation:
      obs.rotation = true;
      obs.translation = TranslationObservability::kNone;
      break;
    case MotionCase::kInsufficient: break;
  }
  return obs;
}

// The spectra Table 1 reads, per pair weight W: e0 <= ... <= e8 of RotationBlock() / W =
// sum M^T M / W (clamped at 0) with its null vector v0 ~ vec_c(R_X); the eigenvalues of
// G_A = sum (I - R_A)^T (I - R_A) / W, whose smallest eigenvector n_A is the common axis of
// one-axis motions; and the eigenvalues of sum t_B t_B^T, the spread of the camera
// translations.
struct MotionSpectra {
  Vector9d rotation = Vector9d::Zero();
  Vector9d null_vector = Vector9d::Zero();
  Eigen::Vector3d hand = Eigen::Vector3d::Zero();
  Eigen::Vector3d hand_axis = Eigen::Vector3d::Zero();
  Eigen::Vector3d camera_translation = Eigen::Vector3d::Zero();
};

MotionSpectra ComputeSpectra(const KroneckerAccumulator& acc, const SegmentBlocks& total) {
  const double W = acc.Weight();
  MotionSpectra spectra;
  const MatB rotation = acc.RotationBlock() / W;
  Eigen::SelfAdjointEigenSolver<MatB> rot_es(rotation);
  spectra.rotation = rot_es.eigenvalues().cwiseMax(0.0);
  spectra.null_vector = rot_es.eigenvectors().col(0);
  const Eigen::Matrix3d G_A = total.N_X.block<3, 3>(9, 9) / W;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> t_es(G_A);
  spectra.hand = t_es.eigenvalues();
  spectra.hand_axis = t_es.eigenvectors().col(0);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> tb_es(CameraTranslationGram(total.N_X));
  spectra.camera_translation = tb_es.eigenvalues();
  return spectra;
}

// The conditioning reported with the solution: the spectra, the gap e1 - e0, and the
// equivalent angles sqrt(e8 / 4) (rotation excitation) and sqrt(e1 / 4) (axis spread).
Conditioning ConditioningOf(const MotionSpectra& spectra) {
  const Vector9d& e = spectra.rotation;
  Conditioning cond;
  cond.rotation_eigenvalues = e;
  cond.rotation_gap = e(1) - e(0);
  cond.rotation_excitation_rad = EquivalentAngle(e(8));
  cond.axis_spread_rad = EquivalentAngle(e(1));
  cond.translation_eigenvalues = spectra.hand;
  return cond;
}

// The spectral tests of Table 1. The noise floor is e0 (the null vector's eigenvalue), kept
// above roundoff of e8: rotation is present when angle(e8) >= min_rotation_rad and
// e8 >= rotation_snr floor; two or more axes when also angle(e1) >= min_axis_spread_rad and
// e1 >= axis_snr (1 + 30 / W) floor, a larger margin with few pairs, where the three noise
// eigenvalues of a one-axis spectrum scatter more. The camera translations spread over a
// plane when the eigenvalues tb0 <= tb1 <= tb2 of sum t_B t_B^T have tb2 > 0 and
// tb1 >= min_translation_spread tb2. The RMS residual of the best rotation is
// sqrt(1.5 e0): for the null vector v = vec_c(R_X) / sqrt(3), each pair contributes
// |R_X - R_A R_X R_B^T|^2 / 3 ~ 2 |delta|^2 / 3 for a residual rotation delta.
struct SpectralTests {
  bool has_rotation = false;
  bool multi_axis = false;
  bool translation_spread = false;
  double rotation_residual_rms_rad = 0.0;
};

SpectralTests ReadSpectra(const MotionSpectra& spectra, const Conditioning& cond, double W,
                          const SolverOptions& options) {
  const Vector9d& e = spectra.rotation;
  const Eigen::Vector3d& tb = spectra.camera_translation;
  SpectralTests tests;
  const double floor = std::max(e(0), 1e-12 * e(8));
  tests.has_rotation = cond.rotation_excitation_rad >= options.min_rotation_rad &&
                       e(8) >= options.rotation_snr * floor;
  const double axis_snr = options.axis_snr * (1.0 + 30.0 / W);
  tests.multi_axis = tests.has_rotation && cond.axis_spread_rad >= options.min_axis_spread_rad &&
                     e(1) >= axis_snr * floor;
  tests.translation_spread = tb(2) > 0.0 && tb(1) >= options.min_translation_spread * tb(2);
  tests.rotation_residual_rms_rad = std::sqrt(1.5 * e(0));
  return tests;
}

// Two or more axes: the two-step rotation, V = unvec_c(v0) normalised by eq. (15) and
// projected onto SO(3), and at it the pure-rotation test (IsPureRotation). Pure rotations
// decouple (paper §3.2): the rotation rows alone give R_X. With det V = 0 there is no
// rotation, and no pure-rotation test either.
void ClassifyMultiAxis(const Vector9d& null_vector, const BlockView& blocks,
                       const SolverOptions& options, MotionClassification* motion) {
  const Eigen::Matrix3d V = UnvecC(null_vector);
  const double f = Eq15Factor(V);
  motion->two_step_ok = f != 0.0;
  if (motion->two_step_ok) motion->two_step_rotation = ProjectToSO3(f * V);
  const double hand_t2 = blocks.total().N_X(12, 12);
  const bool pure_rotation =
      motion->two_step_ok && IsPureRotation(motion->two_step_rotation, blocks, hand_t2, options);
  motion->observability = RowDetermines(
      pure_rotation ? MotionCase::kPureRotation : MotionCase::kGeneral, Eigen::Vector3d::Zero());
}

std::string InconsistentMessage(double rotation_residual_rms_rad) {
  return "inconsistent motions: no rotation fits them (RMS residual " +
         std::to_string(rotation_residual_rms_rad * 180.0 / M_PI) +
         " deg): wrong setup, inverted or mismatched poses, or a time offset?";
}

std::string TooLittleMotionMessage(const SpectralTests& tests) {
  if (tests.has_rotation) return "insufficient motion";
  return tests.translation_spread
             ? "too little motion: no rotation, and the camera translations do not follow the "
               "hand's (not significant against the noise)"
             : "too little motion: no rotation, and translations along fewer than two "
               "directions";
}

// Table 1 (ClassifyMotions, table1.h): the tests in their documented order. Inconsistent
// motions, which no row explains (and whose huge noise floor would hide the rotations), are
// told apart first.
MotionClassification Classify(const KroneckerAccumulator& acc, const BlockView& blocks,
                              const SolverOptions& options) {
  MotionClassification motion;
  const double W = acc.Weight();
  if (!(W > 0.0)) {
    motion.undetermined = "no motion pairs";
    return motion;
  }
  const SegmentBlocks& total = blocks.total();
  const MotionSpectra spectra = ComputeSpectra(acc, total);
  motion.conditioning = ConditioningOf(spectra);
  const SpectralTests tests = ReadSpectra(spectra, motion.conditioning, W, options);
  if (tests.rotation_residual_rms_rad > options.max_rotation_residual_rad) {
    motion.inconsistent = true;
    motion.undetermined = InconsistentMessage(tests.rotation_residual_rms_rad);
  } else if (tests.multi_axis) {
    ClassifyMultiAxis(spectra.null_vector, blocks, options, &motion);
  } else if (tests.has_rotation) {
    motion.observability = RowDetermines(MotionCase::kSingleAxis, spectra.hand_axis);
  } else if (tests.translation_spread &&
             TranslationsSignificant(total, W, options.min_translation_f)) {
    motion.observability = RowDetermines(MotionCase::kPureTranslation, Eigen::Vector3d::Zero());
  } else {
    motion.undetermined = TooLittleMotionMessage(tests);
  }
  return motion;
}

// One pass of the joint solution at weight w_t: minimises rotation rows^2 + w_t translation
// rows^2 from R_X, over SO(3) x R^3 in metric mode (RefineJointOnSO3), by the eq. (21)
// eigenvector with unknown scale (JointRotation, which can fail).
bool JointRotationAtWeight(const KroneckerAccumulator& acc, const BlockView& blocks, double w_t,
                           Eigen::Matrix3d* R_X) {
  if (blocks.metric()) {
    RefineJointOnSO3(acc, blocks.total(), w_t, R_X);
    return true;
  }
  return JointRotation(acc, blocks, w_t, R_X);
}

// The maximum-likelihood translation-row weight at R_X: the ratio of the two row sets'
// residual variances (per pair, a rotation residual spreads 2 |delta|^2 over three
// dimensions, a translation residual sigma_t^2 over three), so
// w_t = r^T (sum M^T M) r / min_t sum |R_X t_B + (I - R_A) t - t_A|^2 with r = vec_c(R_X),
// still free of the length unit. false when the translation fit fails or a cost is zero.
bool MaximumLikelihoodWeight(const KroneckerAccumulator& acc, const BlockView& blocks,
                             const Eigen::Matrix3d& R_X, double* w_t) {
  const TranslationFit first = FitTranslation(R_X, blocks, Eigen::Matrix3d::Identity());
  const Vector9d r = VecC(R_X);
  const double rot_cost = r.dot(acc.RotationBlock() * r);
  if (!(first.ok && first.cost > 0.0 && rot_cost > 0.0)) return false;
  *w_t = rot_cost / first.cost;
  return true;
}

// The joint solution (LinearMethod::kJoint) from the two-step R_X: a first pass at
// JointTranslationWeight (the option, or 1 / mean |t_A|^2), then, with the automatic weight,
// a second pass at the maximum-likelihood weight of the first solution, kept when it
// succeeds. *w_t is the weight of the rotation returned; false when the first pass fails.
bool JointSolution(const KroneckerAccumulator& acc, const BlockView& blocks,
                   const SolverOptions& options, Eigen::Matrix3d* R_X, double* w_t) {
  *w_t = JointTranslationWeight(options, acc.Weight(), blocks.total().N_X(12, 12));
  if (!JointRotationAtWeight(acc, blocks, *w_t, R_X)) return false;
  double w_ml = 0.0;
  if (options.translation_weight == 0.0 && MaximumLikelihoodWeight(acc, blocks, *R_X, &w_ml)) {
    Eigen::Matrix3d R_second = *R_X;
    if (JointRotationAtWeight(acc, blocks, w_ml, &R_second)) {
      *w_t = w_ml;
      *R_X = R_second;
    }
  }
  return true;
}

// Two or more axes: the two-step rotation, refined by the joint solution for general motion
// when options.method is kJoint. Pure rotations keep the two-step rotation whatever the
// method: t_A = 0 leaves vec(R) out of the translation rows, so the joint system has a second
// null vector there.
bool MultiAxisRotation(const KroneckerAccumulator& acc, const BlockView& blocks,
                       const MotionClassification& motion, const SolverOptions& options,
                       HandEyeSolution* sol, Eigen::Matrix3d* R_X) {
  *R_X = motion.two_step_rotation;
  bool ok = motion.two_step_ok;
  if (ok && options.method == LinearMethod::kJoint &&
      sol->observability.motion_case == MotionCase::kGeneral) {
    ok = JointSolution(acc, blocks, options, R_X, &sol->translation_weight);
  }
  if (!ok) sol->message = "rotation null vector is degenerate (det = 0)";
  return ok;
}

// One axis: R_X = R_psi(n_A) R_0 with psi from the translation rows (eqs. 16-19,
// SingleAxisRotation). When they do not fix psi (all motions about one line) nothing is
// determined; free_axis keeps n_A, about which R_X is unknown.
bool OneAxisRotation(const KroneckerAccumulator& acc, const BlockView& blocks,
                     const SolverOptions& options, HandEyeSolution* sol, Eigen::Matrix3d* R_X) {
  Observability& obs = sol->observability;
  if (SingleAxisRotation(acc, blocks, obs.free_axis, options.single_axis_max_angle_std_rad,
                         options.single_axis_min_camera_f, R_X)) {
    return true;
  }
  obs.rotation = false;
  obs.translation = TranslationObservability::kNone;
  sol->message = "rotations share one axis and the translations do not fix the rotation "
                 "about it (motions about one line?): X not determined";
  return false;
}

// Pure translations, t_A = R_X t_B: R_X by orthogonal Procrustes on sum t_A t_B^T.
Eigen::Matrix3d TranslationRotation(const SegmentBlocks& total) {
  return ProjectToSO3(HandCameraCorrelation(total.N_X));
}

// R_X by the method the row of Table 1 allows. false (with the message) when it fails.
bool EstimateRotation(const KroneckerAccumulator& acc, const BlockView& blocks,
                      const MotionClassification& motion, const SolverOptions& options,
                      HandEyeSolution* sol, Eigen::Matrix3d* R_X) {
  switch (sol->observability.motion_case) {
    case MotionCase::kGeneral:
    case MotionCase::kPureRotation:
      return MultiAxisRotation(acc, blocks, motion, options, sol, R_X);
    case MotionCase::kSingleAxis: return OneAxisRotation(acc, blocks, options, sol, R_X);
    case MotionCase::kPureTranslation: *R_X = TranslationRotation(blocks.total()); return true;
    case MotionCase::kInsufficient: break;
  }
  return false;
}

// t_X and the scales given R_X (FitTranslation in the subspace the row allows: R^3, the plane
// orthogonal to free_axis, or nothing), stored in X with R_X. With unknown scale the scales
// are undetermined when the fit says so (non-positive or ill-conditioned), and for pure
// rotations, where lambda R_X t_B + (I - R_A) t_X = 0 is homogeneous in (t_X, lambda);
// an undetermined scale leaves the translation undetermined (and zero). false (with the
// message) when the translation normal equations are singular.
bool EstimateTranslation(const KroneckerAccumulator& acc, const BlockView& blocks,
                         const Eigen::Matrix3d& R_X, const SolverOptions& options,
                         HandEyeSolution* sol) {
  Observability& obs = sol->observability;
  const TranslationFit fit = FitTranslation(R_X, blocks, TranslationBasis(obs));
  if (!fit.ok) {
    sol->message = "translation normal equations are singular";
    obs.translation = TranslationObservability::kNone;
    return false;
  }
  obs.scale = options.known_scale || fit.scale_observable;
  if (!options.known_scale && obs.motion_case == MotionCase::kPureRotation) obs.scale = false;
  if (!obs.scale) obs.translation = TranslationObservability::kNone;
  sol->X.linear() = R_X;
  sol->X.translation() = fit.t;
  if (!obs.scale) {
    sol->X.translation().setZero();
  } else if (!options.known_scale) {
    sol->scales = fit.scales;
    for (int k = 0; k < acc.SegmentCount(); ++k) {
      sol->scale_segments.push_back(acc.SegmentAt(k).segment);
    }
  }
  return true;
}

// Status and message of a solution whose rotation and translation steps succeeded: full when
// the translation is full and every scale determined, partial otherwise.
void StateOutcome(HandEyeSolution* sol) {
  const Observability& obs = sol->observability;
  sol->status = obs.translation == TranslationObservability::kFull && obs.scale
                    ? HandEyeSolution::Status::kFull
                    : HandEyeSolution::Status::kPartial;
  switch (obs.motion_case) {
    case MotionCase::kGeneral: sol->message = "general motion: rotation and translation determined"; break;
    case MotionCase::kPureRotation: sol->message = "pure rotations: decoupled full solution"; break;
    case MotionCase::kSingleAxis: sol->message = "rotations about one axis: translation known up to a line along the free axis"; break;
    case MotionCase::kPureTranslation: sol->message = "pure translations: rotation only"; break;
    case MotionCase::kInsufficient: break;
  }
  if (!obs.scale) sol->message += "; scale not determined";
}

// --- UpdateDiagnostics' steps -------------------------------------------------------------

// Scale lambda_k of block k: 1 in metric mode, and where the solution carries none.
double BlockScale(const HandEyeSolution& sol, const BlockView& blocks, int k) {
  const bool has_scales = !blocks.metric() && static_cast<int>(sol.scales.size()) == blocks.size();
  return has_scales ? sol.scales[static_cast<size_t>(k)] : 1.0;
}

// Residual costs at X and the scales, forgetting-weighted over pairs: of the rotation rows
// per pair, r^T (sum M^T M) r / W with r = vec_c(R_X), and of the translation rows,
// sum_k z_k^T N_X,k z_k with z_k = [lambda_k r; t_X; 1].
struct ResidualCosts {
  double rotation_per_pair = 0.0;
  double translation = 0.0;
};

ResidualCosts ResidualCostsAt(const KroneckerAccumulator& acc, const BlockView& blocks,
                              const HandEyeSolution& sol) {
  const Eigen::Matrix3d R_X = sol.X.linear();
  ResidualCosts costs;
  for (int k = 0; k < blocks.size(); ++k) {
    Eigen::Matrix<double, 13, 1> z;
    z << BlockScale(sol, blocks, k) * VecC(R_X), sol.X.translation(), 1.0;
    costs.translation += std::max(0.0, z.dot(blocks.at(k).N_X * z));
  }
  const Vector9d r = VecC(R_X);
  costs.rotation_per_pair = std::max(0.0, r.dot(acc.RotationBlock() * r)) / acc.Weight();
  return costs;
}

// Per-pair RMS residuals: a rotation residual delta has |R_X - R_A R_X R_B^T|_F^2 =
// 8 sin^2(delta / 2), so the angle is 2 asin(sqrt(cost / 8)); the translation residual is
// sqrt(cost / W).
Residuals RmsResiduals(const ResidualCosts& costs, double W) {
  Residuals res;
  res.rotation_deg_rms =
      2.0 * std::asin(std::min(1.0, std::sqrt(costs.rotation_per_pair / 8.0))) * 180.0 / M_PI;
  res.translation_m_rms = std::sqrt(costs.translation / W);
  return res;
}

// Information of the two row sets on p = [omega; v; lambda_1..K] (the right perturbation
// X Exp(d), d = [omega; v], and the scales with unknown scale). With
// D_r = d vec_c(R_X Exp(omega)) / d omega = (I3 (x) R_X) G:
//   I_r = D_r^T (sum M^T M) D_r / var_r, on omega only;
//   I_t = sum_k E_k^T N_X,k[0:12, 0:12] E_k / var_t,
//         E_k = [lambda_k D_r, 0, r e_k^T; 0, R_X, 0] on [omega; v; lambda].
// A pair's rotation residual is, to first order, a rotation error: three degrees of freedom
// in its nine rows, with |E|_F^2 = 2 |delta|^2 spread over them. So
// var_r = cost_r / (3 W - 3), var_t = cost_t / (3 W - 3 - K), both at least 1e-300.
struct RowInformation {
  MatB rotation;
  MatB translation;
  double var_r = 0.0;
  double var_t = 0.0;
  int np = 0;  // 6 + K
};

RowInformation InformationAt(const KroneckerAccumulator& acc, const BlockView& blocks,
                             const HandEyeSolution& sol, const ResidualCosts& costs) {
  const double W = acc.Weight();
  const Eigen::Matrix3d R_X = sol.X.linear();
  const Vector9d r = VecC(R_X);
  const Matrix9x3d G = HatVecJacobian();
  Matrix9d IkronR = Matrix9d::Zero();
  for (int b = 0; b < 3; ++b) IkronR.block<3, 3>(3 * b, 3 * b) = R_X;
  const Matrix9x3d D_r = IkronR * G;
  const int K = blocks.metric() ? 0 : blocks.size();
  RowInformation info;
  info.np = 6 + K;
  const double dof_r = std::max(1.0, 3.0 * W - 3.0);
  const double dof_t = std::max(1.0, 3.0 * W - 3.0 - K);
  info.var_r = std::max(costs.rotation_per_pair * W / dof_r, 1e-300);
  info.var_t = std::max(costs.translation / dof_t, 1e-300);
  info.rotation = MatB::Zero(info.np, info.np);
  info.rotation.topLeftCorner<3, 3>() = D_r.transpose() * acc.RotationBlock() * D_r / info.var_r;
  info.translation = MatB::Zero(info.np, info.np);
  for (int k = 0; k < blocks.size(); ++k) {
    const double lambda = BlockScale(sol, blocks, k);
    MatB E = MatB::Zero(12, info.np);
    E.block<9, 3>(0, 0) = lambda * D_r;
    E.block<3, 3>(9, 3) = R_X;
    if (!blocks.metric()) E.block<9, 1>(0, 6 + k) = r;
    info.translation += E.transpose() * blocks.at(k).N_X.topLeftCorner<12, 12>() * E / info.var_t;
  }
  return info;
}

// The observable subspace of p: omega, and of the translation-like parameters (v, scales)
// all but the directions Table 1 leaves free: the free axis for kLine, brought into the frame
// of v as R_X^T n, and all of v for kNone. Returns T = [I3, 0; 0, U], p = T q, with U an
// orthonormal basis of the complement of the free directions, and appends each free
// direction as the unit 6-vector [0; v] to *unobservable.
MatB ObservableBasis(const Observability& obs, const Eigen::Matrix3d& R_X, int np,
                     std::vector<Vector6d>* unobservable) {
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
      unobservable->push_back(u);
    }
    // The trailing columns of Q in a QR of `free` span its orthogonal complement (as the
    // trailing columns of U in its SVD do: JacobiSVD gets them from this very QR, of `free`
    // scaled to unit max norm, bit for bit).
    const MatB scaled = free / free.cwiseAbs().maxCoeff();
    const MatB Q = Eigen::ColPivHouseholderQR<MatB>(scaled).householderQ();
    basis = Q.rightCols(nv - n_free);
  }
  MatB T = MatB::Zero(np, 3 + basis.cols());
  T.topLeftCorner<3, 3>().setIdentity();
  T.bottomRightCorner(nv, basis.cols()) = basis;
  return T;
}

// S_w from both row sets, [(I_r + I_t)^-1]_ww: for one axis (the rotation about the common
// axis) and pure translation (all of it) omega is informed by the translation rows,
// whichever method ran.
bool OmegaCovarianceBothRowSets(const MatB& Ir, const MatB& It, Eigen::Matrix3d* Sw) {
  Eigen::FullPivLU<MatB> lu(MatB(Ir + It));
  if (!lu.isInvertible()) return false;
  *Sw = lu.inverse().topLeftCorner<3, 3>();
  return true;
}

// S_w of the joint solution, which minimises rotation rows + w_t translation rows: with the
// unscaled normal matrices A_r = I_r var_r and A_t = I_t var_t, its Hessian is
// H = A_r + w_t A_t and its sandwich covariance H^-1 (var_r A_r + w_t^2 var_t A_t) H^-1.
bool OmegaCovarianceJoint(const MatB& Ir, const MatB& It, double var_r, double var_t, double w,
                          Eigen::Matrix3d* Sw) {
  const MatB A_r = Ir * var_r;
  const MatB A_t = It * var_t;
  const MatB H = A_r + w * A_t;
  Eigen::FullPivLU<MatB> lu(H);
  if (!lu.isInvertible()) return false;
  const MatB H_inv = lu.inverse();
  const MatB C = H_inv * (var_r * A_r + w * w * var_t * A_t) * H_inv;
  *Sw = C.topLeftCorner<3, 3>();
  return true;
}

// S_w of the two-step rotation, from the rotation rows alone: (I_r,ww)^-1.
bool OmegaCovarianceRotationRows(const MatB& Ir, Eigen::Matrix3d* Sw) {
  const Eigen::Matrix3d Ir_w = Ir.topLeftCorner<3, 3>();
  if (!(Ir_w.determinant() > 0.0)) return false;
  *Sw = Ir_w.inverse();
  return true;
}

// omega's covariance S_w as the solution was computed: both row sets for one axis and pure
// translation, the joint sandwich (at the solution's translation weight, or the one
// JointTranslationWeight gives) for kJoint, the rotation rows alone for two-step. false when
// the matrix to invert is singular.
bool OmegaCovariance(const KroneckerAccumulator& acc, const BlockView& blocks,
                     const SolverOptions& options, const HandEyeSolution& sol,
                     const RowInformation& info, const MatB& Ir, const MatB& It,
                     Eigen::Matrix3d* Sw) {
  const MotionCase motion_case = sol.observability.motion_case;
  if (motion_case == MotionCase::kSingleAxis || motion_case == MotionCase::kPureTranslation) {
    return OmegaCovarianceBothRowSets(Ir, It, Sw);
  }
  if (options.method == LinearMethod::kJoint) {
    const double hand_t2 = blocks.total().N_X(12, 12);
    const double w = sol.translation_weight > 0.0
                         ? sol.translation_weight
                         : JointTranslationWeight(options, acc.Weight(), hand_t2);
    return OmegaCovarianceJoint(Ir, It, info.var_r, info.var_t, w, Sw);
  }
  return OmegaCovarianceRotationRows(Ir, Sw);
}

// Covariance of q = [omega; q_p]: given omega, the translation-like parameters q_p minimise
// the translation rows, so dq_p = J domega + noise, J = -I_pp^-1 I_pw, for both methods:
//   cov = [S_w, S_w J^T; J S_w, J S_w J^T + I_pp^-1].
// false when I_pp is singular.
bool ParameterCovariance(const Eigen::Matrix3d& Sw, const MatB& It, MatB* cov) {
  const int m = static_cast<int>(It.cols()) - 3;
  const MatB Ipp = It.bottomRightCorner(m, m);
  const MatB Ipw = It.bottomLeftCorner(m, 3);
  if (!(m == 0 || Ipp.determinant() > 0.0)) return false;
  *cov = MatB::Zero(3 + m, 3 + m);
  cov->topLeftCorner<3, 3>() = Sw;
  if (m > 0) {
    const MatB Ipp_inv = Ipp.inverse();
    const MatB J = -Ipp_inv * Ipw;
    cov->bottomLeftCorner(m, 3) = J * Sw;
    cov->topRightCorner(3, m) = (J * Sw).transpose();
    cov->bottomRightCorner(m, m) = J * Sw * J.transpose() + Ipp_inv;
  }
  return true;
}

// How many times too small the covariance of the pair residuals is, pairs being counted as
// independent. A segment whose m stations were added as stations (AddStation: all pairs)
// reuses each station in m - 1 pairs: for pair rows that are differences of station terms
// the least-squares estimate's variance is m / 2 times what independent pairs would give.
// And its m (m - 1) / 2 pairs' residual variance, fitted, has about m - 2 station-level
// degrees of freedom per row where the pair count suggests m (m - 1) / 2 - 1: another
// (m - 1) / (m - 2). Pairs given one by one (Add) count once. The product over 8 to 60
// stations puts the linear solution's mean NEES near 6 (test/core/calibration_test.cpp,
// "the linear estimate's covariance holds the truth"); without it, 32 to 190.
double PairReuseInflation(const KroneckerAccumulator& acc) {
  double station_pairs = 0.0;
  double inflated = 0.0;
  for (int k = 0; k < acc.SegmentCount(); ++k) {
    const double m = static_cast<double>(acc.StationCount(acc.SegmentAt(k).segment));
    if (m < 3.0) continue;
    const double pairs = 0.5 * m * (m - 1.0);
    station_pairs += pairs;
    inflated += pairs * (0.5 * m) * (m - 1.0) / (m - 2.0);
  }
  const double single_pairs = std::max(0.0, acc.Weight() - station_pairs);
  const double total = single_pairs + station_pairs;
  return total > 0.0 ? std::max(1.0, (single_pairs + inflated) / total) : 1.0;
}

}  // namespace

MotionClassification ClassifyMotions(const KroneckerAccumulator& acc,
                                     const SolverOptions& options) {
  return Classify(acc, BlockView(acc, options.known_scale), options);
}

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
  sol.conditioning.unobservable.clear();
  sol.covariance.setZero();
  const double W = acc.Weight();
  if (!(W > 0.0)) return;
  const BlockView blocks(acc, options.known_scale);
  const ResidualCosts costs = ResidualCostsAt(acc, blocks, sol);
  sol.residuals = RmsResiduals(costs, W);
  // Covariance of X Exp(d) on the observable subspace q of p = T q, mapped back by T.
  const RowInformation info = InformationAt(acc, blocks, sol, costs);
  const MatB T = ObservableBasis(sol.observability, sol.X.linear(), info.np,
                                 &sol.conditioning.unobservable);
  const MatB Ir = T.transpose() * info.rotation * T;
  const MatB It = T.transpose() * info.translation * T;
  Eigen::Matrix3d Sw;
  MatB cov;
  if (!OmegaCovariance(acc, blocks, options, sol, info, Ir, It, &Sw)) return;
  if (!ParameterCovariance(Sw, It, &cov)) return;
  const MatB full = T * cov * T.transpose();
  sol.covariance = PairReuseInflation(acc) * full.topLeftCorner<6, 6>();
}

HandEyeSolution SolveHandEye(const KroneckerAccumulator& acc, const SolverOptions& options) {
  HandEyeSolution sol;
  sol.method = options.method;
  sol.pair_weight = acc.Weight();
  const BlockView blocks(acc, options.known_scale);
  const MotionClassification motion = Classify(acc, blocks, options);
  sol.conditioning = motion.conditioning;
  sol.observability = motion.observability;
  if (!motion.undetermined.empty()) {
    sol.message = motion.undetermined;
    return sol;
  }
  Eigen::Matrix3d R_X = Eigen::Matrix3d::Identity();
  if (!EstimateRotation(acc, blocks, motion, options, &sol, &R_X)) return sol;
  if (!EstimateTranslation(acc, blocks, R_X, options, &sol)) return sol;
  UpdateDiagnostics(acc, options, &sol);
  StateOutcome(&sol);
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
    const Eigen::LLT<MatB> llt(Q);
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
