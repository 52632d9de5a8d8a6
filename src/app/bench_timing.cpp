#include "bench_timing.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "bench_accuracy.h"
#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/incremental_estimator.h"
#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/core/synthetic.h"
#include "handeye/vision/peer_solvers.h"

namespace handeye::app {
namespace {

using Clock = std::chrono::steady_clock;

double MicrosecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::micro>(Clock::now() - start).count();
}

// Keeps the optimiser from dropping a timed computation whose result is otherwise unused.
volatile double g_sink = 0.0;

double BatchMedianUs(vision::PeerMethod method, const std::vector<core::Station>& stations,
                     int repetitions) {
  std::vector<double> us;
  for (int r = 0; r < repetitions; ++r) {
    const Clock::time_point start = Clock::now();
    const vision::PeerResult result = vision::SolveWithPeer(method, core::Setup::kEyeInHand, stations);
    us.push_back(MicrosecondsSince(start));
    g_sink = g_sink + result.X.translation()(0);
  }
  return Quantile(&us, 0.5);
}

}  // namespace

std::vector<TimingRow> RunTiming(const TimingOptions& options) {
  // The estimator as it stands after N - 1 stations of a consecutive stream, with the full
  // solution of that moment; the timed update brings in the N-th station.
  // The full solve timed is the two-step one: the 9x9 eigen-decomposition of the rotation
  // block with the Table 1 classification, conditioning and covariance.
  core::EstimatorOptions two_step;
  two_step.solver.method = core::LinearMethod::kTwoStep;
  struct State {
    explicit State(const core::EstimatorOptions& o) : before(o) {}
    core::IncrementalEstimator before;
    core::HandEyeSolution previous;
    core::MotionPair newest;
  };
  const size_t count = options.stations.size();
  std::vector<TimingRow> rows(count);
  std::vector<std::vector<State>> states(count);
  std::vector<std::vector<core::Station>> batch_stations(count);
  for (size_t i = 0; i < count; ++i) {
    rows[i].stations = options.stations[i];
    for (int stream = 0; stream < options.streams; ++stream) {
      core::ProtocolOptions protocol;
      protocol.stations = options.stations[i];
      const core::SyntheticDataset data = core::MakeProtocolDataset(
          protocol, options.seed * 7919u + static_cast<uint64_t>(stream) * 104729u + 17u);
      if (stream == 0) batch_stations[i] = data.stations;
      const std::vector<core::MotionPair> pairs =
          core::MakePairs(data.setup, data.stations, core::PairPolicy::kConsecutive);
      State state(two_step);
      for (size_t k = 0; k + 1 < pairs.size(); ++k) state.before.AddPair(pairs[k]);
      state.previous = state.before.Solve();
      state.newest = pairs.back();
      states[i].push_back(std::move(state));
    }
  }

  // Rounds visit every station count in turn, so that a burst of load from other processes
  // lands on all of them alike rather than on one.
  std::vector<std::vector<double>> add_us(count), full_us(count), warm_us(count);
  for (int r = 0; r < options.repetitions; ++r) {
    for (size_t i = 0; i < count; ++i) {
      for (const State& state : states[i]) {
        {
          core::IncrementalEstimator estimator = state.before;
          const Clock::time_point start = Clock::now();
          estimator.AddPair(state.newest);
          add_us[i].push_back(MicrosecondsSince(start));
          g_sink = g_sink + estimator.accumulator().Weight();
        }
        core::HandEyeSolution full, warm;
        {
          core::IncrementalEstimator estimator = state.before;
          const Clock::time_point start = Clock::now();
          estimator.AddPair(state.newest);
          full = estimator.Solve();
          full_us[i].push_back(MicrosecondsSince(start));
        }
        {
          core::IncrementalEstimator estimator = state.before;
          const Clock::time_point start = Clock::now();
          estimator.AddPair(state.newest);
          warm = estimator.SolveWarm(state.previous);
          warm_us[i].push_back(MicrosecondsSince(start));
        }
        if (r == 0 && full.usable() && warm.usable()) {
          TimingRow& row = rows[i];
          const double rot = core::RotationAngle(warm.X.linear().transpose() * full.X.linear()) *
                             180.0 / M_PI;
          const double trans = (warm.X.translation() - full.X.translation()).norm() * 1000.0;
          row.warm_vs_full_rot_deg = std::max(row.warm_vs_full_rot_deg, rot);
          row.warm_vs_full_trans_mm = std::max(row.warm_vs_full_trans_mm, trans);
        }
      }
    }
  }

  for (size_t i = 0; i < count; ++i) {
    TimingRow& row = rows[i];
    const int n = row.stations;
    row.samples = static_cast<int>(full_us[i].size());
    row.add_median_us = Quantile(&add_us[i], 0.5);
    row.full_median_us = Quantile(&full_us[i], 0.5);
    row.full_p99_us = Quantile(&full_us[i], 0.99);
    row.warm_median_us = Quantile(&warm_us[i], 0.5);
    row.warm_p99_us = Quantile(&warm_us[i], 0.99);

    // Batch cost grows as N^2 (all pairs): fewer repetitions for large N.
    const double scale = std::max(1.0, static_cast<double>(n) / 30.0);
    row.batch_repetitions = std::max(
        options.min_batch_repetitions,
        static_cast<int>(std::lround(options.max_batch_repetitions / (scale * scale))));
    row.batch_repetitions = std::min(row.batch_repetitions, options.max_batch_repetitions);
    row.tsai_median_us =
        BatchMedianUs(vision::PeerMethod::kTsai, batch_stations[i], row.batch_repetitions);
    row.park_median_us =
        BatchMedianUs(vision::PeerMethod::kPark, batch_stations[i], row.batch_repetitions);
  }
  return rows;
}

}  // namespace handeye::app
