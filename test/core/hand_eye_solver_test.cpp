#include "handeye/core/hand_eye_solver.h"

#include <algorithm>
#include <vector>

#include <catch2/catch.hpp>

#include "core/table1.h"
#include "handeye/core/incremental_estimator.h"
#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::core {
namespace {

using test::IsometryNear;
using test::RotationError;
using test::TranslationError;

// Exact data: the null vector of a well-conditioned 9x9 block is found to ~1e-13; the tests
// ask for 1e-9, which also covers the translation solve at metre scale.
constexpr double kExactTol = 1e-9;

KroneckerAccumulator Accumulate(const SyntheticDataset& data, PairPolicy policy) {
  KroneckerAccumulator acc;
  for (const MotionPair& p : MakePairs(data.setup, data.stations, policy)) REQUIRE(acc.Add(p));
  return acc;
}

HandEyeSolution SolveDataset(const SyntheticDataset& data, PairPolicy policy,
                             const SolverOptions& options) {
  return SolveHandEye(Accumulate(data, policy), options);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST_CASE("Exact data: every setup, scale mode, pair policy and method recovers X",
          "[solver]") {
  const int seed = GENERATE(range(0, 20));
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const PairPolicy policy = GENERATE(PairPolicy::kAll, PairPolicy::kConsecutive);
  const LinearMethod method = GENERATE(LinearMethod::kTwoStep, LinearMethod::kJoint);
  const bool known_scale = GENERATE(true, false);
  FamilyOptions fo;
  fo.setup = setup;
  fo.stations = 8;
  fo.camera_unit_m = known_scale ? 1.0 : 0.37;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed));
  SolverOptions so;
  so.method = method;
  so.known_scale = known_scale;
  const HandEyeSolution sol = SolveDataset(data, policy, so);
  INFO("seed " << seed << " setup " << static_cast<int>(setup) << " method " << ToString(method)
               << " known_scale " << known_scale << ": " << sol.message);
  REQUIRE(sol.status == HandEyeSolution::Status::kFull);
  CHECK(sol.observability.motion_case == MotionCase::kGeneral);
  CHECK_THAT(sol.X, IsometryNear(data.X, kExactTol, kExactTol));
  if (!known_scale) {
    REQUIRE(sol.scales.size() == 1);
    CHECK(sol.scales[0] == Approx(0.37).margin(kExactTol));
  }
  // Residuals come from the normal equations (r^T N r), so cancellation limits them to
  // about sqrt(eps) times the data's magnitude, not eps.
  CHECK(sol.residuals.rotation_deg_rms < 1e-5);
  CHECK(sol.residuals.translation_m_rms < 1e-7);
}

TEST_CASE("Exact protocol data is recovered by both methods", "[solver]") {
  const int seed = GENERATE(range(0, 20));
  ProtocolOptions po;
  po.noise_scale = 0.0;
  const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed));
  for (LinearMethod m : {LinearMethod::kTwoStep, LinearMethod::kJoint}) {
    SolverOptions so;
    so.method = m;
    const HandEyeSolution sol = SolveDataset(data, PairPolicy::kAll, so);
    REQUIRE(sol.status == HandEyeSolution::Status::kFull);
    CHECK_THAT(sol.X, IsometryNear(data.X, kExactTol, kExactTol));
  }
}

TEST_CASE("Several scale segments each get their own scale", "[solver]") {
  const int seed = GENERATE(range(0, 10));
  FamilyOptions fo;
  fo.stations = 12;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed));
  // Three SfM tracks with different units.
  const double units[3] = {0.5, 2.0, 0.03};
  std::vector<Station> stations = data.stations;
  for (size_t i = 0; i < stations.size(); ++i) {
    const int s = static_cast<int>(i / 4);
    stations[i].segment = s;
    stations[i].T_cam_ref.translation() /= units[s];
  }
  for (LinearMethod m : {LinearMethod::kTwoStep, LinearMethod::kJoint}) {
    KroneckerAccumulator acc;
    for (const MotionPair& p : MakePairs(data.setup, stations, PairPolicy::kAll)) acc.Add(p);
    SolverOptions so;
    so.known_scale = false;
    so.method = m;
    const HandEyeSolution sol = SolveHandEye(acc, so);
    INFO(ToString(m) << ": " << sol.message);
    REQUIRE(sol.status == HandEyeSolution::Status::kFull);
    CHECK_THAT(sol.X, IsometryNear(data.X, kExactTol, kExactTol));
    REQUIRE(sol.scales.size() == 3);
    for (int s = 0; s < 3; ++s) CHECK(sol.scales[s] == Approx(units[s]).epsilon(kExactTol));
    CHECK(sol.scale_segments == std::vector<int>{0, 1, 2});
  }
}

// --- Table 1 -----------------------------------------------------------------------------

// Two pure translations along one direction (and the camera's along another).
KroneckerAccumulator TranslationsAlongOneDirection() {
  KroneckerAccumulator acc;
  MotionPair p;
  p.A.translation() = Eigen::Vector3d(0.1, 0.0, 0.0);
  p.B.translation() = Eigen::Vector3d(0.0, 0.1, 0.0);
  acc.Add(p);
  p.A.translation() *= 2.0;
  p.B.translation() *= 2.0;
  acc.Add(p);
  return acc;
}

struct CaseExpectation {
  MotionFamily family;
  MotionCase motion_case;
  TranslationObservability translation;
  HandEyeSolution::Status status;
};

TEST_CASE("Table 1: each motion family is classified and solved as the paper says", "[solver][table1]") {
  const CaseExpectation c = GENERATE(
      CaseExpectation{MotionFamily::kGeneral, MotionCase::kGeneral, TranslationObservability::kFull,
                      HandEyeSolution::Status::kFull},
      CaseExpectation{MotionFamily::kPureRotation, MotionCase::kPureRotation,
                      TranslationObservability::kFull, HandEyeSolution::Status::kFull},
      CaseExpectation{MotionFamily::kSingleAxis, MotionCase::kSingleAxis,
                      TranslationObservability::kLine, HandEyeSolution::Status::kPartial},
      CaseExpectation{MotionFamily::kPureTranslation, MotionCase::kPureTranslation,
                      TranslationObservability::kNone, HandEyeSolution::Status::kPartial});
  const double noise = GENERATE(0.0, 1e-3);
  const bool known_scale = GENERATE(true, false);
  const int seed = GENERATE(range(0, 10));
  FamilyOptions fo;
  fo.family = c.family;
  fo.stations = 12;
  fo.rot_noise_rad = noise;
  fo.trans_noise_m = noise;
  fo.axis = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  fo.camera_unit_m = known_scale ? 1.0 : 0.25;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed) + 1000);
  SolverOptions so;
  so.known_scale = known_scale;
  const HandEyeSolution sol = SolveDataset(data, PairPolicy::kAll, so);
  INFO("family " << static_cast<int>(c.family) << " noise " << noise << " known_scale "
                 << known_scale << " seed " << seed << ": " << sol.message << " eig "
                 << sol.conditioning.rotation_eigenvalues.transpose());
  // Pure hand rotations carry nothing metric: with camera translations known only up to
  // scale, translation and scale stay undetermined (the unknown-scale extension of Table 1).
  const bool metric_free = !known_scale && c.family == MotionFamily::kPureRotation;
  const TranslationObservability translation =
      metric_free ? TranslationObservability::kNone : c.translation;
  CHECK(sol.observability.motion_case == c.motion_case);
  CHECK(sol.observability.translation == translation);
  CHECK(sol.observability.scale == !metric_free);
  CHECK(sol.status == (metric_free ? HandEyeSolution::Status::kPartial : c.status));
  REQUIRE(sol.observability.rotation);

  // Exact data: 1e-9; 1 mrad / 1 mm noise on 12 stations: a few mrad and millimetres.
  const double rot_tol = noise == 0.0 ? kExactTol : 0.01;
  const double trans_tol = noise == 0.0 ? kExactTol : 0.02;
  CHECK(RotationError(sol.X, data.X) < rot_tol);
  if (translation == TranslationObservability::kFull) {
    CHECK(TranslationError(sol.X, data.X) < trans_tol);
  }
  if (c.translation == TranslationObservability::kLine) {
    // The free axis is the common rotation axis in the ee frame; t is t_perp.
    CHECK(std::abs(sol.observability.free_axis.dot(fo.axis)) > 1.0 - (noise == 0.0 ? 1e-12 : 1e-4));
    const Eigen::Vector3d n = sol.observability.free_axis;
    const Eigen::Vector3d t_perp = data.X.translation() - n.dot(data.X.translation()) * n;
    CHECK((sol.X.translation() - t_perp).norm() < trans_tol);
    CHECK(std::abs(sol.X.translation().dot(n)) < 1e-12);
    REQUIRE(sol.conditioning.unobservable.size() == 1);
  }
  if (translation == TranslationObservability::kNone) {
    CHECK(sol.conditioning.unobservable.size() == 3);
  }
  if (!known_scale && c.family != MotionFamily::kPureRotation) {
    REQUIRE(sol.scales.size() == 1);
    CHECK(sol.scales[0] == Approx(0.25).epsilon(noise == 0.0 ? kExactTol : 0.05));
  }
}

struct RowExpectation {
  MotionFamily family;
  MotionCase motion_case;
  TranslationObservability translation;
};

TEST_CASE("ClassifyMotions puts each exact motion family in its Table 1 row", "[solver][table1]") {
  const RowExpectation row = GENERATE(
      RowExpectation{MotionFamily::kGeneral, MotionCase::kGeneral, TranslationObservability::kFull},
      RowExpectation{MotionFamily::kPureRotation, MotionCase::kPureRotation,
                     TranslationObservability::kFull},
      RowExpectation{MotionFamily::kSingleAxis, MotionCase::kSingleAxis,
                     TranslationObservability::kLine},
      RowExpectation{MotionFamily::kPureTranslation, MotionCase::kPureTranslation,
                     TranslationObservability::kNone});
  const Setup setup = GENERATE(Setup::kEyeInHand, Setup::kEyeToHand);
  const bool known_scale = GENERATE(true, false);
  const int seed = GENERATE(range(0, 5));
  FamilyOptions fo;
  fo.family = row.family;
  fo.setup = setup;
  fo.stations = 12;
  fo.axis = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  fo.camera_unit_m = known_scale ? 1.0 : 0.25;
  const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed) + 2000);
  const KroneckerAccumulator acc = Accumulate(data, PairPolicy::kAll);
  SolverOptions so;
  so.known_scale = known_scale;
  const MotionClassification c = ClassifyMotions(acc, so);
  INFO("family " << static_cast<int>(row.family) << " setup " << static_cast<int>(setup)
                 << " known_scale " << known_scale << " seed " << seed << ": " << c.undetermined
                 << " eig " << c.conditioning.rotation_eigenvalues.transpose());
  CHECK(c.undetermined.empty());
  CHECK_FALSE(c.inconsistent);
  CHECK(c.observability.motion_case == row.motion_case);
  CHECK(c.observability.rotation);
  // What the row promises; the scale (undetermined for pure rotations with unknown scale) is
  // the translation step's.
  CHECK(c.observability.translation == row.translation);
  CHECK(c.observability.scale);
  const bool multi_axis =
      row.motion_case == MotionCase::kGeneral || row.motion_case == MotionCase::kPureRotation;
  if (multi_axis) {
    // Exact data: the two-step rotation is R_X.
    REQUIRE(c.two_step_ok);
    CHECK(RotationAngle(c.two_step_rotation.transpose() * data.X.linear()) < kExactTol);
    CHECK(c.conditioning.axis_spread_rad >= so.min_axis_spread_rad);
  } else {
    CHECK_FALSE(c.two_step_ok);
  }
  if (row.motion_case == MotionCase::kSingleAxis) {
    // One axis leaves three null eigenvalues: rotation present, no axis spread; the free axis
    // is the common axis in the hand frame.
    CHECK(c.conditioning.rotation_excitation_rad >= so.min_rotation_rad);
    CHECK(c.conditioning.axis_spread_rad < so.min_axis_spread_rad);
    CHECK(std::abs(c.observability.free_axis.dot(fo.axis)) > 1.0 - 1e-12);
  } else {
    CHECK(c.observability.free_axis == Eigen::Vector3d::Zero());
  }
  if (row.motion_case == MotionCase::kPureTranslation) {
    CHECK(c.conditioning.rotation_excitation_rad < so.min_rotation_rad);
  }
  // SolveHandEye reports this classification and these spectra.
  const HandEyeSolution sol = SolveHandEye(acc, so);
  CHECK(sol.observability.motion_case == c.observability.motion_case);
  CHECK(sol.conditioning.rotation_eigenvalues == c.conditioning.rotation_eigenvalues);
  CHECK(sol.conditioning.translation_eigenvalues == c.conditioning.translation_eigenvalues);
}

TEST_CASE("ClassifyMotions says why nothing is determined", "[solver][table1]") {
  SolverOptions so;
  SECTION("no pairs") {
    const MotionClassification c = ClassifyMotions(KroneckerAccumulator(), so);
    CHECK(c.undetermined == "no motion pairs");
    CHECK(c.observability.motion_case == MotionCase::kInsufficient);
  }
  SECTION("translations along one direction") {
    const MotionClassification c = ClassifyMotions(TranslationsAlongOneDirection(), so);
    CHECK(c.observability.motion_case == MotionCase::kInsufficient);
    CHECK_FALSE(c.observability.rotation);
    CHECK_FALSE(c.inconsistent);
    CHECK_THAT(c.undetermined, Catch::Contains("fewer than two directions"));
  }
  SECTION("eye-in-hand data paired as eye-to-hand") {
    ProtocolOptions po;
    po.stations = 10;
    po.noise_scale = 0.0;
    const SyntheticDataset data = MakeProtocolDataset(po, 31);
    KroneckerAccumulator acc;
    for (const MotionPair& p : MakePairs(Setup::kEyeToHand, data.stations, PairPolicy::kAll)) {
      acc.Add(p);
    }
    const MotionClassification c = ClassifyMotions(acc, so);
    CHECK(c.inconsistent);
    CHECK(c.observability.motion_case == MotionCase::kInsufficient);
    CHECK_FALSE(c.observability.rotation);
    CHECK_THAT(c.undetermined, Catch::Contains("inconsistent motions"));
  }
}

TEST_CASE("Rotations about one and the same line leave X undetermined", "[solver][table1]") {
  // Every hand pose turns about one fixed line in space (an orbit about a vertical axis through
  // a point): every A turns about the same line, and so does every B. Rotating X about that
  // line maps a solution to another, so the translations cannot fix psi (eqs. 16-19 assume
  // distinct parallel screw axes); the solver must say so rather than return a psi from noise.
  const double noise = GENERATE(0.0, 1e-4, 1e-3);
  const bool known_scale = GENERATE(true, false);
  const int seed = GENERATE(range(0, 5));
  uint64_t state = static_cast<uint64_t>(seed) + 4242;
  const Eigen::Isometry3d X = RandomProtocolPose(&state, 0.2, 0.9, 0.05, 0.3);
  const Eigen::Isometry3d Z = RandomProtocolPose(&state, 0.2, 0.9, 0.5, 1.5);
  const Eigen::Isometry3d H0 = RandomProtocolPose(&state, 0.2, 0.9, 0.5, 1.0);
  const Eigen::Vector3d centre(0.4, -0.2, 0.1);
  std::vector<Station> stations;
  for (int i = 0; i < 10; ++i) {
    Eigen::Isometry3d orbit = Eigen::Isometry3d::Identity();
    orbit.linear() = ExpSO3((0.8 * (i / 9.0) - 0.4) * Eigen::Vector3d::UnitZ());
    orbit.translation() = centre - orbit.linear() * centre;
    Station s;
    s.T_base_ee = orbit * H0;
    s.T_cam_ref = X.inverse() * s.T_base_ee.inverse() * Z;
    s.T_cam_ref = s.T_cam_ref * MakeIsometry(noise * Eigen::Vector3d(StandardNormal(&state),
                                                                      StandardNormal(&state),
                                                                      StandardNormal(&state)),
                                              noise * Eigen::Vector3d(StandardNormal(&state),
                                                                      StandardNormal(&state),
                                                                      StandardNormal(&state)));
    if (!known_scale) s.T_cam_ref.translation() /= 0.5;
    stations.push_back(s);
  }
  KroneckerAccumulator acc;
  for (const MotionPair& p : MakePairs(Setup::kEyeInHand, stations, PairPolicy::kAll)) acc.Add(p);
  SolverOptions so;
  so.known_scale = known_scale;
  const HandEyeSolution sol = SolveHandEye(acc, so);
  INFO("noise " << noise << " known_scale " << known_scale << " seed " << seed << ": " << sol.message);
  CHECK(sol.status == HandEyeSolution::Status::kInsufficient);
  CHECK(sol.observability.motion_case == MotionCase::kSingleAxis);
  CHECK_FALSE(sol.observability.rotation);
  CHECK(std::abs(sol.observability.free_axis.dot(H0.linear().transpose() * Eigen::Vector3d::UnitZ())) >
        0.99);
  CHECK_THAT(sol.message, Catch::Contains("do not fix the rotation about it"));
}

TEST_CASE("Motions that no X explains are reported inconsistent, not classified", "[solver]") {
  // Eye-in-hand data paired as eye-to-hand (the user picked the wrong setup): the rotation
  // angles still agree, so the gate passes every pair, but no rotation fits. Without the
  // check the huge noise floor hid the rotations and the data came out as "pure translation".
  const int seed = GENERATE(range(0, 10));
  ProtocolOptions po;
  po.stations = 10;
  const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed) + 31);
  KroneckerAccumulator acc;
  for (const MotionPair& p : MakePairs(Setup::kEyeToHand, data.stations, PairPolicy::kAll)) acc.Add(p);
  const HandEyeSolution sol = SolveHandEye(acc, SolverOptions());
  INFO(sol.message);
  CHECK(sol.status == HandEyeSolution::Status::kInsufficient);
  CHECK_FALSE(sol.observability.rotation);
  CHECK_THAT(sol.message, Catch::Contains("inconsistent motions"));
  // The right setup on the same stations is fine.
  KroneckerAccumulator right;
  for (const MotionPair& p : MakePairs(Setup::kEyeInHand, data.stations, PairPolicy::kAll)) right.Add(p);
  CHECK(SolveHandEye(right, SolverOptions()).status == HandEyeSolution::Status::kFull);
}

TEST_CASE("Too little motion determines nothing and says so", "[solver][table1]") {
  KroneckerAccumulator acc;
  SolverOptions so;
  CHECK(SolveHandEye(acc, so).status == HandEyeSolution::Status::kInsufficient);
  CHECK_THAT(SolveHandEye(acc, so).message, Catch::Contains("no motion pairs"));
  const HandEyeSolution sol = SolveHandEye(TranslationsAlongOneDirection(), so);
  CHECK(sol.status == HandEyeSolution::Status::kInsufficient);
  CHECK(sol.observability.motion_case == MotionCase::kInsufficient);
  CHECK_FALSE(sol.observability.rotation);
  CHECK_THAT(sol.message, Catch::Contains("too little motion"));
}

// --- Invariances and accuracy -------------------------------------------------------------

TEST_CASE("Two-step and joint solutions do not depend on the length unit", "[solver]") {
  const int seed = GENERATE(range(0, 10));
  ProtocolOptions po;
  const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed));
  std::vector<Station> mm = data.stations;
  for (Station& s : mm) {
    s.T_base_ee.translation() *= 1000.0;
    s.T_cam_ref.translation() *= 1000.0;
  }
  for (LinearMethod m : {LinearMethod::kTwoStep, LinearMethod::kJoint}) {
    SolverOptions so;
    so.method = m;
    KroneckerAccumulator acc_m;
    KroneckerAccumulator acc_mm;
    for (const MotionPair& p : MakePairs(data.setup, data.stations, PairPolicy::kAll)) acc_m.Add(p);
    for (const MotionPair& p : MakePairs(data.setup, mm, PairPolicy::kAll)) acc_mm.Add(p);
    const HandEyeSolution a = SolveHandEye(acc_m, so);
    const HandEyeSolution b = SolveHandEye(acc_mm, so);
    Eigen::Isometry3d b_in_m = b.X;
    b_in_m.translation() /= 1000.0;
    // Only rounding differs: the blocks scale by 1e3 and 1e6 exactly up to ulps.
    CHECK_THAT(b_in_m, IsometryNear(a.X, 1e-10, 1e-10));
    CHECK(b.residuals.translation_m_rms / 1000.0 == Approx(a.residuals.translation_m_rms).epsilon(1e-8));
  }
}

TEST_CASE("Joint solution stays accurate for small rotations where two-step degrades",
          "[solver]") {
  std::vector<double> err_two_step;
  std::vector<double> err_joint;
  for (int seed = 0; seed < 40; ++seed) {
    ProtocolOptions po;
    po.gripper_min_angle_rad = 0.5 * M_PI / 180.0;
    po.gripper_max_angle_rad = 2.0 * M_PI / 180.0;
    const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed));
    SolverOptions so;
    so.method = LinearMethod::kTwoStep;
    err_two_step.push_back(RotationError(SolveDataset(data, PairPolicy::kAll, so).X, data.X));
    so.method = LinearMethod::kJoint;
    err_joint.push_back(RotationError(SolveDataset(data, PairPolicy::kAll, so).X, data.X));
  }
  INFO("median rotation error two-step " << Median(err_two_step) << " joint " << Median(err_joint));
  CHECK(Median(err_joint) < 0.5 * Median(err_two_step));
}

TEST_CASE("With noise the error shrinks as stations are added", "[solver]") {
  const LinearMethod m = GENERATE(LinearMethod::kTwoStep, LinearMethod::kJoint);
  std::vector<double> median_rot;
  std::vector<double> median_trans;
  for (int n : {5, 20, 80}) {
    std::vector<double> er;
    std::vector<double> et;
    for (int seed = 0; seed < 30; ++seed) {
      ProtocolOptions po;
      po.stations = n;
      const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed));
      SolverOptions so;
      so.method = m;
      const HandEyeSolution sol = SolveDataset(data, PairPolicy::kAll, so);
      er.push_back(RotationError(sol.X, data.X));
      et.push_back(TranslationError(sol.X, data.X));
    }
    median_rot.push_back(Median(er));
    median_trans.push_back(Median(et));
  }
  INFO(ToString(m) << " rot " << median_rot[0] << " " << median_rot[1] << " " << median_rot[2]
                   << " trans " << median_trans[0] << " " << median_trans[1] << " " << median_trans[2]);
  // Four times the stations: the error should roughly halve; demand a clear decrease.
  CHECK(median_rot[1] < 0.8 * median_rot[0]);
  CHECK(median_rot[2] < 0.8 * median_rot[1]);
  CHECK(median_trans[1] < 0.8 * median_trans[0]);
  CHECK(median_trans[2] < 0.8 * median_trans[1]);
}

TEST_CASE("Covariance is consistent with the actual error on independent pairs", "[solver]") {
  // Disjoint station pairs (0,1), (2,3), ... are independent, as the covariance assumes
  // (consecutive and all-pairs data share stations, which makes it optimistic). The mean
  // squared Mahalanobis error of a 6-dof estimate should then be near 6; linearisation and
  // the variance estimated from 20 pairs make it approximate: accept [4, 9].
  const LinearMethod m = GENERATE(LinearMethod::kTwoStep, LinearMethod::kJoint);
  double sum = 0.0;
  const int trials = 300;
  for (int seed = 0; seed < trials; ++seed) {
    FamilyOptions fo;
    fo.stations = 40;
    fo.rot_noise_rad = 2e-3;
    fo.trans_noise_m = 2e-3;
    const SyntheticDataset data = MakeFamilyDataset(fo, static_cast<uint64_t>(seed));
    KroneckerAccumulator acc;
    for (size_t i = 0; i + 1 < data.stations.size(); i += 2) {
      acc.Add(MakePair(data.setup, data.stations[i], data.stations[i + 1]));
    }
    SolverOptions so;
    so.method = m;
    const HandEyeSolution sol = SolveHandEye(acc, so);
    REQUIRE(sol.status == HandEyeSolution::Status::kFull);
    Vector6d d;
    d.head<3>() = LogSO3(data.X.linear().transpose() * sol.X.linear());
    d.tail<3>() = data.X.linear().transpose() * (sol.X.translation() - data.X.translation());
    sum += d.dot(sol.covariance.inverse() * d);
  }
  const double mean = sum / trials;
  INFO(ToString(m) << ": mean squared Mahalanobis error " << mean);
  CHECK(mean > 4.0);
  CHECK(mean < 9.0);
}

// --- Gate and estimator -------------------------------------------------------------------

TEST_CASE("The screw-congruence gate rejects injected outlier pairs", "[solver][gate]") {
  const int seed = GENERATE(range(0, 10));
  ProtocolOptions po;
  po.stations = 12;
  const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed));
  IncrementalEstimator est;
  std::vector<MotionPair> pairs = MakePairs(data.setup, data.stations, PairPolicy::kConsecutive);
  int injected_angle = 0;
  int injected_pitch = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    MotionPair p = pairs[k];
    if (k % 4 == 1) {
      // A camera-motion rotation 15 degrees off in angle.
      const Eigen::Vector3d w = LogSO3(p.B.linear());
      p.B.linear() = ExpSO3(w * (1.0 + 0.26 / w.norm()));
      ++injected_angle;
    } else if (k % 4 == 3) {
      // The camera moved 1.5 m more along its screw axis than the hand.
      p.B.translation() += 1.5 * LogSO3(p.B.linear()).normalized();
      ++injected_pitch;
    }
    est.AddPair(p);
  }
  CHECK(est.counters().angle_mismatch == injected_angle);
  CHECK(est.counters().pitch_mismatch == injected_pitch);
  CHECK(est.counters().accepted == static_cast<int64_t>(pairs.size()) - injected_angle - injected_pitch);
  const HandEyeSolution sol = est.Solve();
  REQUIRE(sol.usable());
  CHECK(RotationError(sol.X, data.X) < 0.02);
  {
    MotionPair bad = pairs[0];
    bad.B.translation().x() = std::nan("");
    CHECK(est.AddPair(bad) == GateVerdict::kNonFinite);
    CHECK(est.counters().non_finite == 1);
  }
}

TEST_CASE("Warm-started solve matches the full solve", "[solver]") {
  const int seed = GENERATE(range(0, 10));
  ProtocolOptions po;
  po.stations = 30;
  const SyntheticDataset data = MakeProtocolDataset(po, static_cast<uint64_t>(seed));
  // The warm solve refines the two-step null vector: compare it with the full two-step.
  EstimatorOptions eo;
  eo.solver.method = LinearMethod::kTwoStep;
  IncrementalEstimator est(eo);
  HandEyeSolution previous;
  for (const MotionPair& p : MakePairs(data.setup, data.stations, PairPolicy::kConsecutive)) {
    est.AddPair(p);
    const HandEyeSolution full = est.Solve();
    if (!previous.usable() || !full.usable()) {
      previous = full;
      continue;
    }
    const HandEyeSolution warm = est.SolveWarm(previous);
    // The warm solve must differ from the full one by a small fraction of the estimate's own
    // standard deviation: 5% of it.
    const double sigma_rot = std::sqrt(full.covariance.topLeftCorner<3, 3>().trace());
    const double sigma_trans = std::sqrt(full.covariance.bottomRightCorner<3, 3>().trace());
    CHECK_THAT(warm.X, IsometryNear(full.X, 0.05 * sigma_rot, 0.05 * sigma_trans));
    previous = warm;
  }
}

}  // namespace
}  // namespace handeye::core

namespace handeye::core {
namespace {

TEST_CASE("Truly planar motion (no axial translation) with unknown scale", "[solver][table1]") {
  // The axial part of the camera translation is what carries lambda in the one-axis
  // parametrisation; without it the rotation about the axis must still come out, and lambda
  // from the in-plane rows.
  const int seed = GENERATE(range(0, 10));
  uint64_t state = static_cast<uint64_t>(seed) + 77;
  const Eigen::Isometry3d X = RandomProtocolPose(&state, 0.2, 0.9, 0.05, 0.3);
  const Eigen::Isometry3d Z = RandomProtocolPose(&state, 0.2, 0.9, 0.5, 1.5);
  const double unit = 0.3;
  std::vector<Station> stations;
  for (int i = 0; i < 6; ++i) {
    const double angle = 1.6 * (Uniform01(&state) - 0.5);
    const Eigen::Vector3d t(Uniform01(&state) - 0.5, Uniform01(&state) - 0.5, 0.0);
    Station s;
    s.T_base_ee = MakeIsometry(angle * Eigen::Vector3d::UnitZ(), t);
    s.T_cam_ref = X.inverse() * s.T_base_ee.inverse() * Z;
    s.T_cam_ref.translation() /= unit;
    stations.push_back(s);
  }
  KroneckerAccumulator acc;
  for (const MotionPair& p : MakePairs(Setup::kEyeInHand, stations, PairPolicy::kAll)) acc.Add(p);
  SolverOptions so;
  so.known_scale = false;
  const HandEyeSolution sol = SolveHandEye(acc, so);
  INFO(sol.message);
  REQUIRE(sol.observability.motion_case == MotionCase::kSingleAxis);
  CHECK(RotationError(sol.X, X) < kExactTol);
  REQUIRE(sol.scales.size() == 1);
  CHECK(sol.scales[0] == Approx(unit).epsilon(kExactTol));
}

TEST_CASE("The pitch test compares magnitudes near pi, where the axis sign is ambiguous",
          "[solver][gate]") {
  // B is A conjugated by X, with its angle pushed just past pi by noise: LogSO3 then returns
  // the opposite axis, so the signed pitches disagree although the motion is consistent.
  const Eigen::Isometry3d X = MakeIsometry(Eigen::Vector3d(0.2, -0.3, 0.4), Eigen::Vector3d(0.1, 0.0, 0.05));
  const Eigen::Vector3d n = Eigen::Vector3d(1.0, 2.0, -0.5).normalized();
  MotionPair p;
  p.A = MakeIsometry((M_PI - 2e-3) * n, 0.2 * n + Eigen::Vector3d(0.0, 0.05, 0.1));
  p.B = X.inverse() * p.A * X;
  const Eigen::Vector3d n_B = LogSO3(p.B.linear()).normalized();
  p.B.linear() = ExpSO3((M_PI + 2e-3) * n_B);  // 4 mrad of angle noise across pi
  CHECK(CheckScrewCongruence(p, true, ScrewGateOptions()) == GateVerdict::kAccepted);
  // A real axial mismatch near pi is still caught.
  p.B.translation() += 1.0 * n_B;
  CHECK(CheckScrewCongruence(p, true, ScrewGateOptions()) == GateVerdict::kPitchMismatch);
}

}  // namespace
}  // namespace handeye::core
