#include "handeye/robot/time_offset.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/Eigenvalues>

#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/lie.h"

namespace handeye::robot {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

int64_t ToMicroseconds(double seconds) { return std::llround(seconds * 1e6); }

std::string Milliseconds(double seconds) {
  std::ostringstream os;
  os.precision(4);
  os << seconds * 1e3 << " ms";
  return os.str();
}

// The stations and pairs of the cost, fixed once so that every candidate offset is judged on
// the same data.
struct Problem {
  std::vector<CameraSample> stations;   // sorted by camera utime
  std::vector<std::pair<int, int>> pairs;  // indices into stations, i < j
};

// Camera samples whose stamps, shifted by any offset in [lo_us, hi_us], fall within the robot
// stream, sorted by stamp.
std::vector<CameraSample> OverlappingSamples(const std::vector<RobotSample>& robot,
                                             const std::vector<CameraSample>& camera,
                                             int64_t lo_us, int64_t hi_us) {
  std::vector<CameraSample> inside;
  if (robot.empty()) return inside;
  const int64_t first = robot.front().utime;
  const int64_t last = robot.back().utime;
  for (const CameraSample& sample : camera) {
    if (sample.utime + lo_us >= first && sample.utime + hi_us <= last) inside.push_back(sample);
  }
  std::stable_sort(inside.begin(), inside.end(),
                   [](const CameraSample& a, const CameraSample& b) { return a.utime < b.utime; });
  return inside;
}

// Median of the positive steps between the sorted stamps, seconds; 0 when there is none.
double MedianPeriodS(std::vector<int64_t> stamps) {
  std::sort(stamps.begin(), stamps.end());
  std::vector<int64_t> steps;
  for (size_t k = 1; k < stamps.size(); ++k) {
    if (stamps[k] > stamps[k - 1]) steps.push_back(stamps[k] - stamps[k - 1]);
  }
  if (steps.empty()) return 0.0;
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  return 1e-6 * static_cast<double>(steps[steps.size() / 2]);
}

template <typename Sample>
double MedianPeriodS(const std::vector<Sample>& samples) {
  std::vector<int64_t> stamps;
  stamps.reserve(samples.size());
  for (const Sample& sample : samples) stamps.push_back(sample.utime);
  return MedianPeriodS(std::move(stamps));
}

// At most `count` of `samples`, evenly spread over them (first and last included).
std::vector<CameraSample> SpreadEvenly(const std::vector<CameraSample>& samples, int count) {
  const int n = static_cast<int>(samples.size());
  if (n <= count) return samples;
  std::vector<CameraSample> chosen;
  chosen.reserve(count);
  for (int k = 0; k < count; ++k) {
    const int64_t index = static_cast<int64_t>(k) * (n - 1) / (count - 1);
    chosen.push_back(samples[static_cast<size_t>(index)]);
  }
  return chosen;
}

// The informative pairs (camera rotation at least min_angle), at most max_pairs of them evenly
// taken in (i, j) order, which gives every station partners spread over the whole recording.
// The camera motion does not depend on the offset, so neither does the choice. Two passes
// (count, then pick) keep memory to the pairs kept.
std::vector<std::pair<int, int>> InformativePairs(const std::vector<CameraSample>& stations,
                                                  double min_angle_rad, int max_pairs) {
  const int n = static_cast<int>(stations.size());
  std::vector<Eigen::Matrix3d> R_cam_ref(stations.size());
  for (int i = 0; i < n; ++i) R_cam_ref[i] = stations[i].T_cam_ref.linear();
  const auto informative = [&](int i, int j) {
    // B = T_cam_ref(i) T_cam_ref(j)^-1 (core::MakePair), for either setup.
    return core::RotationAngle(R_cam_ref[i] * R_cam_ref[j].transpose()) >= min_angle_rad;
  };
  int64_t total = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) total += informative(i, j) ? 1 : 0;
  }
  std::vector<std::pair<int, int>> pairs;
  if (total == 0) return pairs;
  const int64_t keep = std::min<int64_t>(total, max_pairs);
  pairs.reserve(static_cast<size_t>(keep));
  int64_t q = 0;  // index among the informative pairs
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      if (!informative(i, j)) continue;
      // Keep pair q when floor(q * keep / total) steps up: `keep` evenly spaced picks.
      if ((q + 1) * keep / total > q * keep / total) pairs.emplace_back(i, j);
      ++q;
    }
  }
  return pairs;
}

struct Cost {
  double value = kInf;  // mean squared rotation residual, rad^2
  int pairs = 0;        // pairs whose stations were both associated
  int stations = 0;     // distinct stations in those pairs
};

// The cost of one candidate offset: associate, accumulate the rotation rows of every pair
// whose two stations were kept, and read the best rotation's residual off the spectrum.
Cost CostAt(const std::vector<RobotSample>& robot, const Problem& problem, core::Setup setup,
            int64_t offset_us, const TimeOffsetOptions& options) {
  AssociationOptions association;
  association.time_offset_us = offset_us;
  association.max_dt_us = options.max_dt_us;
  const AssociationResult associated = AssociateByTime(robot, problem.stations, association);

  // AssociateByTime keeps camera-sample order: walk both to find where each station went.
  std::vector<int> slot(problem.stations.size(), -1);
  size_t next = 0;
  for (size_t k = 0; k < problem.stations.size() && next < associated.stations.size(); ++k) {
    if (associated.stations[next].utime == problem.stations[k].utime + offset_us) {
      slot[k] = static_cast<int>(next++);
    }
  }

  core::Matrix9d kronecker = core::Matrix9d::Zero();
  std::vector<char> used(problem.stations.size(), 0);
  Cost cost;
  for (const auto& [i, j] : problem.pairs) {
    if (slot[i] < 0 || slot[j] < 0) continue;
    const core::MotionPair pair =
        core::MakePair(setup, associated.stations[slot[i]], associated.stations[slot[j]]);
    kronecker += core::Matrix9d::Identity() - core::RotationRows(pair.A.linear(), pair.B.linear());
    used[i] = used[j] = 1;
    ++cost.pairs;
  }
  cost.stations = static_cast<int>(std::count(used.begin(), used.end(), 1));
  if (cost.pairs < options.min_pairs) return cost;
  // M = I9 - K with K = R_B (x) R_A orthogonal, so M^T M = 2 I9 - K - K^T: the rotation block
  // is 2 W I9 - S - S^T with S = sum K, a ninth of the work of summing M^T M.
  const core::Matrix9d block = 2.0 * cost.pairs * core::Matrix9d::Identity() - kronecker -
                               kronecker.transpose();
  // For the null vector vec(R_X) / sqrt(3) a pair contributes |R_X - R_A R_X R_B^T|^2 / 3,
  // about 2 |delta|^2 / 3 for its residual rotation delta: 1.5 e0 / W is the mean |delta|^2.
  Eigen::SelfAdjointEigenSolver<core::Matrix9d> spectrum(block / cost.pairs,
                                                         Eigen::EigenvaluesOnly);
  const double e0 = std::max(spectrum.eigenvalues()(0), 0.0);
  cost.value = std::isfinite(e0) ? 1.5 * e0 : kInf;
  return cost;
}

// Golden-section search for the minimum of f on [a, b], to a bracket narrower than tol.
// Returns the best abscissa evaluated; *best_value its value.
template <typename F>
double GoldenSection(const F& f, double a, double b, double tol, double* best_value) {
  const double inv_phi = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - inv_phi * (b - a);
  double d = a + inv_phi * (b - a);
  double fc = f(c);
  double fd = f(d);
  while (b - a > tol) {
    if (fc < fd) {
      b = d;
      d = c;
      fd = fc;
      c = b - inv_phi * (b - a);
      fc = f(c);
    } else {
      a = c;
      c = d;
      fc = fd;
      d = a + inv_phi * (b - a);
      fd = f(d);
    }
  }
  *best_value = std::min(fc, fd);
  return fc < fd ? c : d;
}

// The cost of candidate offsets on one fixed problem. The refinement reads it smoothed: the
// mean over `shifts` offsets spread evenly across one robot sample period. Linear
// interpolation between noisy robot samples has the most noise exactly at a sample, so the
// raw cost has a cusp wherever shifted camera stamps meet robot stamps, which pushes a
// minimum there off by a fraction of a millisecond; averaging over a period makes that
// noise term nearly constant, while the quadratic signal k (dt - dt0)^2 keeps its minimum
// and its curvature.
class OffsetCost {
 public:
  OffsetCost(const std::vector<RobotSample>& robot, const Problem& problem, core::Setup setup,
             const TimeOffsetOptions& options, double robot_period_s)
      : robot_(robot), problem_(problem), setup_(setup), options_(options) {
    const int n = options.smoothing_shifts;
    for (int q = 0; q < n; ++q) shifts_s_.push_back(((q + 0.5) / n - 0.5) * robot_period_s);
  }
  Cost Raw(double seconds) const {
    return CostAt(robot_, problem_, setup_, ToMicroseconds(seconds), options_);
  }
  double Smoothed(double seconds) const {
    double sum = 0.0;
    for (double shift : shifts_s_) sum += Raw(seconds + shift).value;
    return sum / static_cast<double>(shifts_s_.size());
  }
  // Farthest the smoothing reaches beyond the offset asked for, seconds.
  static double Reach(const TimeOffsetOptions& options, double robot_period_s) {
    return options.smoothing_shifts > 1 ? 0.5 * robot_period_s : 0.0;
  }

 private:
  const std::vector<RobotSample>& robot_;
  const Problem& problem_;
  core::Setup setup_;
  const TimeOffsetOptions& options_;
  std::vector<double> shifts_s_;
};

struct Grid {
  std::vector<double> seconds;
  std::vector<double> values;
  int best = 0;
  double largest = 0.0;  // largest finite value
};

// The raw cost on the grid lo, lo + step, ..., hi (the step shortened to divide the range).
Grid SearchGrid(const OffsetCost& cost, double lo, double hi, double step) {
  const int steps = std::max(2, static_cast<int>(std::ceil((hi - lo) / step)));
  Grid grid;
  grid.seconds.resize(steps + 1);
  grid.values.resize(steps + 1);
  for (int k = 0; k <= steps; ++k) {
    grid.seconds[k] = lo + (hi - lo) * k / steps;
    grid.values[k] = cost.Raw(grid.seconds[k]).value;
    if (grid.values[k] < grid.values[grid.best]) grid.best = k;
    if (std::isfinite(grid.values[k])) grid.largest = std::max(grid.largest, grid.values[k]);
  }
  return grid;
}

// Grid step: the given one, else the median camera period, at most a tenth of the half range.
double GridStepS(const TimeOffsetOptions& options, const std::vector<CameraSample>& camera) {
  if (options.grid_step_s > 0.0) return options.grid_step_s;
  const double period = MedianPeriodS(camera);
  const double finest = 0.1 * options.half_range_s;
  return period > 0.0 ? std::min(period, finest) : finest;
}

// Standard deviation of the offset at the minimum. The cost is c = S / W, S the sum over
// the W pairs of |delta_k|^2, so as least squares in dt alone var(dt) = 2 sigma^2 / S''
// with sigma^2 = c / 3 the variance of one residual component: var = 2 c / (3 W c''). That
// treats pairs as independent, but each station's noise enters all of its m = 2 W / n
// pairs (n stations in them): the gradient term of a station collects m copies of its own
// velocity and one of each partner's, which for partners of unrelated orientation
// multiplies the variance by (m + 1) / 2 (exact for disjoint pairs, m = 1). Hence
// var = (m + 1) c / (3 W c''), c from the raw cost at the minimum and c'' from the
// smoothed cost's central second difference.
double OffsetStdS(const Cost& at, double curvature) {
  const double m = 2.0 * at.pairs / std::max(at.stations, 1);
  return std::sqrt((m + 1.0) * at.value / (3.0 * at.pairs * curvature));
}

TimeOffsetEstimate Refused(TimeOffsetEstimate result, TimeOffsetEstimate::Status status,
                           std::string message) {
  result.status = status;
  result.message = std::move(message);
  result.std_seconds = 0.0;
  return result;
}

std::string Range(double lo, double hi) {
  return "[" + Milliseconds(lo) + ", " + Milliseconds(hi) + "]";
}

}  // namespace

void TimeOffsetOptions::Validate() const {
  const auto fail = [](const char* field, const std::string& rule, double value) {
    std::ostringstream os;
    os << "TimeOffsetOptions." << field << " must be " << rule << ", got " << value;
    throw std::invalid_argument(os.str());
  };
  if (!std::isfinite(center_s)) fail("center_s", "finite", center_s);
  if (!(half_range_s > 0.0) || !std::isfinite(half_range_s)) {
    fail("half_range_s", "> 0 and finite", half_range_s);
  }
  if (!(grid_step_s >= 0.0) || !(grid_step_s <= half_range_s)) {
    fail("grid_step_s", "in [0, half_range_s]", grid_step_s);
  }
  // Offsets are applied in whole microseconds.
  if (!(tolerance_s >= 1e-6) || !(tolerance_s <= half_range_s)) {
    fail("tolerance_s", "in [1e-6, half_range_s]", tolerance_s);
  }
  if (!(curvature_step_s >= 1e-5) || !(curvature_step_s <= half_range_s)) {
    fail("curvature_step_s", "in [1e-5, half_range_s]", curvature_step_s);
  }
  if (min_stations < 2) fail("min_stations", ">= 2", min_stations);
  if (max_stations < min_stations) fail("max_stations", ">= min_stations", max_stations);
  if (min_pairs < 1) fail("min_pairs", ">= 1", min_pairs);
  if (max_pairs < min_pairs) fail("max_pairs", ">= min_pairs", max_pairs);
  if (!(min_pair_angle_rad > 0.0) || !(min_pair_angle_rad < M_PI)) {
    fail("min_pair_angle_rad", "in (0, pi)", min_pair_angle_rad);
  }
  if (!(min_cost_rise > 0.0) || !std::isfinite(min_cost_rise)) {
    fail("min_cost_rise", "> 0 and finite", min_cost_rise);
  }
  if (smoothing_shifts < 1) fail("smoothing_shifts", ">= 1", smoothing_shifts);
  if (max_dt_us < 0) fail("max_dt_us", ">= 0", static_cast<double>(max_dt_us));
}

int64_t TimeOffsetEstimate::offset_us() const { return ToMicroseconds(seconds); }

TimeOffsetEstimate EstimateTimeOffset(const std::vector<RobotSample>& robot,
                                      const std::vector<CameraSample>& camera, core::Setup setup,
                                      const TimeOffsetOptions& options) {
  using Status = TimeOffsetEstimate::Status;
  TimeOffsetEstimate result;
  const double lo = options.center_s - options.half_range_s;
  const double hi = options.center_s + options.half_range_s;
  const double robot_period_s = MedianPeriodS(robot);
  const double reach = options.curvature_step_s + OffsetCost::Reach(options, robot_period_s);

  // Stations: camera samples inside the robot stream at every offset evaluated, so that the
  // cost always sees the same stations.
  Problem problem;
  problem.stations = SpreadEvenly(
      OverlappingSamples(robot, camera, ToMicroseconds(lo - reach), ToMicroseconds(hi + reach)),
      options.max_stations);
  result.stations = static_cast<int>(problem.stations.size());
  if (robot.size() < 2 || result.stations < options.min_stations) {
    return Refused(result, Status::kTooFewSamples,
                   "too few samples: " + std::to_string(result.stations) +
                       " camera samples lie within the " + std::to_string(robot.size()) +
                       " robot samples for every offset in " + Range(lo, hi) + ", at least " +
                       std::to_string(options.min_stations) + " needed");
  }
  problem.pairs =
      InformativePairs(problem.stations, options.min_pair_angle_rad, options.max_pairs);
  result.pairs = static_cast<int>(problem.pairs.size());
  if (result.pairs < options.min_pairs) {
    return Refused(result, Status::kNoRotation,
                   "no rotation: " + std::to_string(result.pairs) +
                       " pairs of camera samples rotate by " +
                       std::to_string(options.min_pair_angle_rad) + " rad or more, at least " +
                       std::to_string(options.min_pairs) +
                       " needed (a stationary or only translating arm does not show the offset)");
  }

  const OffsetCost cost(robot, problem, setup, options, robot_period_s);
  const Grid grid = SearchGrid(cost, lo, hi, GridStepS(options, camera));
  const int best = grid.best;
  result.seconds = grid.seconds[best];
  result.cost = grid.values[best];
  if (!std::isfinite(result.cost) || grid.largest < (1.0 + options.min_cost_rise) * result.cost) {
    return Refused(result, Status::kFlatCost,
                   "flat cost: over " + Range(lo, hi) + " the rotation residual rises from " +
                       std::to_string(result.cost) + " to " + std::to_string(grid.largest) +
                       " rad^2 only: the arm turns too little or too slowly to show the offset");
  }
  if (best == 0 || best + 1 == static_cast<int>(grid.seconds.size())) {
    return Refused(result, Status::kAtRangeEdge,
                   "the cost is lowest at the edge of the range, " + Milliseconds(result.seconds) +
                       " of " + Range(lo, hi) +
                       ": the offset may lie beyond it; widen or move the range");
  }

  // Refinement of the smoothed cost between the grid neighbours of the minimum.
  double refined_value = kInf;
  result.seconds = GoldenSection([&](double s) { return cost.Smoothed(s); },
                                 grid.seconds[best - 1], grid.seconds[best + 1],
                                 options.tolerance_s, &refined_value);
  const double h = options.curvature_step_s;
  const double curvature = (cost.Smoothed(result.seconds + h) - 2.0 * refined_value +
                            cost.Smoothed(result.seconds - h)) / (h * h);
  const Cost at = cost.Raw(result.seconds);
  result.cost = at.value;
  result.pairs = at.pairs;
  if (!(curvature > 0.0) || !std::isfinite(curvature) || !std::isfinite(at.value)) {
    return Refused(result, Status::kFlatCost,
                   "flat cost: no curvature at the minimum " + Milliseconds(result.seconds) +
                       ": the offset is not determined");
  }
  result.std_seconds = OffsetStdS(at, curvature);
  result.status = Status::kOk;
  result.message = "time offset " + Milliseconds(result.seconds) + " +- " +
                   Milliseconds(result.std_seconds) + " from " +
                   std::to_string(result.stations) + " stations, " +
                   std::to_string(result.pairs) + " pairs (RMS rotation residual " +
                   std::to_string(std::sqrt(result.cost) * 180.0 / M_PI) + " deg)";
  return result;
}

const char* ToString(TimeOffsetEstimate::Status status) {
  switch (status) {
    case TimeOffsetEstimate::Status::kOk:
      return "ok";
    case TimeOffsetEstimate::Status::kTooFewSamples:
      return "too_few_samples";
    case TimeOffsetEstimate::Status::kNoRotation:
      return "no_rotation";
    case TimeOffsetEstimate::Status::kFlatCost:
      return "flat_cost";
    case TimeOffsetEstimate::Status::kAtRangeEdge:
      return "at_range_edge";
  }
  return "unknown";
}

}  // namespace handeye::robot
