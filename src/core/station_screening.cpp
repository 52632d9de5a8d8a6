#include "handeye/core/station_screening.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"

namespace handeye::core {

namespace {

// Median of |r| over isotropic 3-D Gaussian residuals with unit sigma per component: the
// median of the chi distribution with 3 degrees of freedom.
constexpr double kChi3Median = 1.5382;

// Relative level below which residuals are rounding, not noise.
constexpr double kRoundingFloor = 1e-9;

// Hypotheses are scored by the medians of their residuals over at most this many stations,
// spread evenly over the set: a median of 64 locates the bulk as well as one of thousands
// (a breakdown point of one half either way), and scoring stays independent of N. The chosen
// hypothesis is then evaluated on every station.
constexpr size_t kScoringStations = 64;

double Median(std::vector<double> values) {
  values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
               values.end());
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
  return values[mid];
}

// One hypothesis: X (with the scale of its segment when the scale is unknown) and Z from the
// three stations it was solved from.
struct Hypothesis {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
  int segment = 0;
  double scale = 1.0;
  bool has_scale = true;
};

bool SolveTriplet(const std::vector<Station>& stations, Setup setup, const SolverOptions& solver,
                  const int (&idx)[3], Hypothesis* h) {
  KroneckerAccumulator acc;
  for (int a = 0; a < 3; ++a) {
    for (int b = a + 1; b < 3; ++b) {
      if (!acc.Add(MakePair(setup, stations[static_cast<size_t>(idx[a])],
                            stations[static_cast<size_t>(idx[b])]))) {
        return false;
      }
    }
  }
  // A hypothesis only has to tell the bulk from the outliers, and the refinement that follows
  // starts from the full linear solution: the two-step solution of the triplet suffices,
  // without the joint solution's iterations on SO(3).
  SolverOptions two_step = solver;
  two_step.method = LinearMethod::kTwoStep;
  const HandEyeSolution sol = SolveHandEye(acc, two_step);
  if (!sol.usable() || !sol.observability.rotation) return false;
  h->X = sol.X;
  h->segment = stations[static_cast<size_t>(idx[0])].segment;
  h->has_scale = solver.known_scale || (sol.observability.scale && !sol.scales.empty());
  h->scale = solver.known_scale || sol.scales.empty() ? 1.0 : sol.scales.front();
  // Z: the chordal mean of H X C over the three stations.
  Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  for (int a = 0; a < 3; ++a) {
    const Station& s = stations[static_cast<size_t>(idx[a])];
    Eigen::Isometry3d C = s.T_cam_ref;
    C.translation() *= h->scale;
    const Eigen::Isometry3d Z = HandPose(setup, s.T_base_ee) * h->X * C;
    R_sum += Z.linear();
    t_sum += Z.translation();
  }
  h->Z.linear() = ProjectToSO3(R_sum);
  h->Z.translation() = t_sum / 3.0;
  return IsValidRigid(h->Z) && IsValidRigid(h->X);
}

// Residual of every station against a hypothesis: Z^-1 H X C, rotation angle and translation
// norm (NaN where the hypothesis has no scale for the station). With unknown scale each
// segment has its own reference frame: for a segment other than the hypothesis's, its
// rotation is found from X and that segment's stations (the chordal mean of H X C, taken
// again over the half that agree best with it), and only rotations are judged there.
void StationResiduals(const std::vector<Station>& stations, Setup setup, bool known_scale,
                      const Hypothesis& h, std::vector<double>* rot, std::vector<double>* trans) {
  rot->resize(stations.size());
  trans->resize(stations.size());
  const Eigen::Isometry3d Z_inv = h.Z.inverse();
  std::map<int, std::vector<size_t>> others;  // segment -> stations
  for (size_t i = 0; i < stations.size(); ++i) {
    const Station& s = stations[i];
    if (!known_scale && s.segment != h.segment) {
      others[s.segment].push_back(i);
      continue;
    }
    const bool scaled = known_scale || h.has_scale;
    Eigen::Isometry3d C = s.T_cam_ref;
    C.translation() *= known_scale ? 1.0 : h.scale;
    const Eigen::Isometry3d E = Z_inv * HandPose(setup, s.T_base_ee) * h.X * C;
    (*rot)[i] = RotationAngle(E.linear());
    (*trans)[i] = scaled ? E.translation().norm() : std::numeric_limits<double>::quiet_NaN();
  }
  for (const auto& [segment, members] : others) {
    std::vector<Eigen::Matrix3d> R(members.size());
    Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < members.size(); ++k) {
      const Station& s = stations[members[k]];
      R[k] = HandPose(setup, s.T_base_ee).linear() * h.X.linear() * s.T_cam_ref.linear();
      sum += R[k];
    }
    Eigen::Matrix3d R_Z = ProjectToSO3(sum);
    std::vector<double> angles(members.size());
    for (size_t k = 0; k < members.size(); ++k) angles[k] = RotationAngle(R_Z.transpose() * R[k]);
    const double median = Median(angles);
    sum.setZero();
    for (size_t k = 0; k < members.size(); ++k) {
      if (angles[k] <= median) sum += R[k];
    }
    R_Z = ProjectToSO3(sum);
    for (size_t k = 0; k < members.size(); ++k) {
      (*rot)[members[k]] = RotationAngle(R_Z.transpose() * R[k]);
      (*trans)[members[k]] = std::numeric_limits<double>::quiet_NaN();
    }
  }
}

// The station triplets to try: all of them when there are at most max_hypotheses, else a
// deterministic random draw of distinct stations of one segment.
std::vector<std::array<int, 3>> Triplets(const std::vector<Station>& stations, int max_hypotheses,
                                         uint64_t seed) {
  std::vector<std::array<int, 3>> out;
  const int n = static_cast<int>(stations.size());
  const double all = static_cast<double>(n) * (n - 1) * (n - 2) / 6.0;
  if (all <= max_hypotheses) {
    for (int a = 0; a < n; ++a)
      for (int b = a + 1; b < n; ++b)
        for (int c = b + 1; c < n; ++c) {
          if (stations[static_cast<size_t>(a)].segment == stations[static_cast<size_t>(b)].segment &&
              stations[static_cast<size_t>(a)].segment == stations[static_cast<size_t>(c)].segment) {
            out.push_back({a, b, c});
          }
        }
    return out;
  }
  uint64_t state = seed;
  auto draw = [&state, n]() {
    return std::min(n - 1, static_cast<int>(Uniform01(&state) * n));
  };
  // Rejection sampling; the bound on attempts guards against sets with no triplet of one
  // segment.
  for (int attempt = 0; attempt < 20 * max_hypotheses && static_cast<int>(out.size()) < max_hypotheses;
       ++attempt) {
    const int a = draw();
    const int b = draw();
    const int c = draw();
    if (a == b || a == c || b == c) continue;
    const int seg = stations[static_cast<size_t>(a)].segment;
    if (stations[static_cast<size_t>(b)].segment != seg ||
        stations[static_cast<size_t>(c)].segment != seg) {
      continue;
    }
    out.push_back({a, b, c});
  }
  return out;
}

// Survival function of chi-square with even k: exp(-x/2) sum_{j < k/2} (x/2)^j / j!.
double ChiSquareTailEven(double x, int k) {
  const double h = 0.5 * x;
  double term = 1.0;
  double sum = 1.0;
  for (int j = 1; j < k / 2; ++j) {
    term *= h / j;
    sum += term;
  }
  return std::exp(-h) * sum;
}

double NormalQuantile(double p) {
  // Bisection on the complementary error function: plenty fast for a threshold computed once.
  double lo = -40.0;
  double hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

}  // namespace

void ScreeningOptions::Validate() const {
  if (min_stations < 4) {
    throw std::invalid_argument("screening.min_stations must be >= 4, got " +
                                std::to_string(min_stations));
  }
  if (max_hypotheses < 1) {
    throw std::invalid_argument("screening.max_hypotheses must be >= 1, got " +
                                std::to_string(max_hypotheses));
  }
  if (!(consensus_sigmas > 0.0) || !std::isfinite(consensus_sigmas)) {
    throw std::invalid_argument("screening.consensus_sigmas must be > 0, got " +
                                std::to_string(consensus_sigmas));
  }
  if (!(outlier_probability > 0.0 && outlier_probability < 1.0)) {
    throw std::invalid_argument("screening.outlier_probability must be in (0, 1), got " +
                                std::to_string(outlier_probability));
  }
}

ConsensusResult FindConsensus(const std::vector<Station>& stations, Setup setup,
                              const SolverOptions& solver, const ScreeningOptions& options) {
  options.Validate();
  ConsensusResult result;
  const size_t n = stations.size();
  result.inlier.assign(n, true);
  if (n < 3) {
    result.message = "consensus needs at least 3 stations, got " + std::to_string(n);
    return result;
  }
  // Score every usable hypothesis by the medians of its residuals.
  std::vector<Hypothesis> hypotheses;
  std::vector<double> median_rot;
  std::vector<double> median_trans;
  std::vector<double> rot;
  std::vector<double> trans;
  std::vector<Station> scoring;
  const size_t step = (n + kScoringStations - 1) / kScoringStations;
  for (size_t i = 0; i < n; i += step) scoring.push_back(stations[i]);
  for (const std::array<int, 3>& t : Triplets(stations, options.max_hypotheses, options.seed)) {
    Hypothesis h;
    const int idx[3] = {t[0], t[1], t[2]};
    if (!SolveTriplet(stations, setup, solver, idx, &h)) continue;
    StationResiduals(scoring, setup, solver.known_scale, h, &rot, &trans);
    const double mr = Median(rot);
    const double mt = Median(trans);
    if (!std::isfinite(mr)) continue;
    hypotheses.push_back(h);
    median_rot.push_back(mr);
    median_trans.push_back(mt);
  }
  result.hypotheses = static_cast<int>(hypotheses.size());
  if (hypotheses.empty()) {
    result.message = "no station triplet determines a hand-eye rotation";
    return result;
  }
  // Each median against the smallest one: a score without units. A zero median (exact data)
  // is replaced by the smallest positive one, and where none is positive that term is 0.
  auto smallest_positive = [](const std::vector<double>& v) {
    double best = std::numeric_limits<double>::infinity();
    for (double x : v) {
      if (std::isfinite(x) && x > 0.0) best = std::min(best, x);
    }
    return best;
  };
  const double rot_ref = smallest_positive(median_rot);
  const double trans_ref = smallest_positive(median_trans);
  // Hypotheses without a scale (unknown-scale mode) cannot judge translations: where any
  // hypothesis can, only those compete.
  const bool any_translation = std::any_of(median_trans.begin(), median_trans.end(),
                                           [](double m) { return std::isfinite(m); });
  size_t best = 0;
  double best_score = std::numeric_limits<double>::infinity();
  for (size_t h = 0; h < hypotheses.size(); ++h) {
    if (any_translation && !std::isfinite(median_trans[h])) continue;
    double score = std::isfinite(rot_ref) ? median_rot[h] / rot_ref : 0.0;
    if (std::isfinite(trans_ref) && std::isfinite(median_trans[h])) score += median_trans[h] / trans_ref;
    if (score < best_score) {
      best_score = score;
      best = h;
    }
  }
  const Hypothesis& h = hypotheses[best];
  result.X = h.X;
  result.Z = h.Z;
  StationResiduals(stations, setup, solver.known_scale, h, &result.rotation_residual_rad,
                   &result.translation_residual);
  // Floors keep exact data (residuals at rounding level) from rejecting rounding noise.
  double distance2 = 0.0;
  for (const Station& s : stations) distance2 += s.T_cam_ref.translation().squaredNorm();
  const double distance = std::sqrt(distance2 / static_cast<double>(n)) * (solver.known_scale ? 1.0 : h.scale);
  result.rotation_sigma_rad =
      std::max(Median(result.rotation_residual_rad) / kChi3Median, kRoundingFloor);
  result.translation_sigma =
      std::max(Median(result.translation_residual) / kChi3Median, kRoundingFloor * distance);
  for (size_t i = 0; i < n; ++i) {
    const double r = result.rotation_residual_rad[i];
    const double t = result.translation_residual[i];
    bool ok = !(r > options.consensus_sigmas * result.rotation_sigma_rad);
    if (std::isfinite(t) && std::isfinite(result.translation_sigma)) {
      ok = ok && !(t > options.consensus_sigmas * result.translation_sigma);
    }
    result.inlier[i] = ok && std::isfinite(r);
  }
  result.ok = true;
  return result;
}

double ChiSquareQuantile(double p, int k) {
  if (!(p > 0.0 && p < 1.0) || k < 1) {
    throw std::invalid_argument("ChiSquareQuantile: need p in (0, 1) and k >= 1");
  }
  if (k % 2 == 0) {
    const double tail = 1.0 - p;
    double lo = 0.0;
    double hi = 10.0 * k + 200.0;
    for (int i = 0; i < 200 && hi - lo > 1e-13 * hi; ++i) {
      const double mid = 0.5 * (lo + hi);
      if (ChiSquareTailEven(mid, k) > tail) {
        lo = mid;
      } else {
        hi = mid;
      }
    }
    return 0.5 * (lo + hi);
  }
  const double z = NormalQuantile(p);
  const double a = 2.0 / (9.0 * k);
  const double c = 1.0 - a + z * std::sqrt(a);
  return k * c * c * c;
}

double StudentizedStationQuantile(double p, double dof) {
  if (!(p > 0.0 && p < 1.0) || !(dof > 0.0) || !std::isfinite(dof)) {
    throw std::invalid_argument("StudentizedStationQuantile: need p in (0, 1) and dof > 0");
  }
  const double b = 0.5 * dof;
  auto tail = [b, dof](double q) {  // P(6 F > q), q = 6 f
    const double x = q / (q + dof);
    return std::pow(1.0 - x, b) * (1.0 + b * x + 0.5 * b * (b + 1.0) * x * x);
  };
  const double target = 1.0 - p;
  double lo = 0.0;
  double hi = ChiSquareQuantile(p, 6);
  while (tail(hi) > target) hi *= 2.0;  // heavier than chi-square: the quantile is above it
  for (int i = 0; i < 200 && hi - lo > 1e-13 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (tail(mid) > target) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

}  // namespace handeye::core
