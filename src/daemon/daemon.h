#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cpu_budget.h"
#include "daemon_log.h"
#include "reconstruction_worker.h"
#include "refinement_worker.h"
#include "handeye/io/lcm_bus.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/lcm_outputs.h"
#include "handeye/io/scenario_file.h"
#include "handeye/pipeline/station_estimator.h"
#include "handeye/pipeline/station_taker.h"

namespace handeye::daemon {

/// Counters of what the daemon received and refused, by kind (status_t carries them).
struct DaemonCounters {
  int64_t joint_states_received = 0;
  int64_t frames_received = 0;
  int64_t commands_received = 0;
  int64_t rejected_decode = 0;   ///< undecodable or truncated messages, any input channel
  int64_t rejected_invalid = 0;  ///< decoded but unusable: joint names/counts/NaN, image content
  int64_t stations_paused = 0;   ///< stations seen while paused (not used)
  int64_t estimates_published = 0;
  int64_t state_writes = 0;
};

/// Where the refinement of each station runs.
enum class RefinementMode {
  /// In the handler of the frame that closed the station, before its estimate is published:
  /// one refined estimate per station, deterministic (replays).
  kInline,
  /// On a RefinementWorker thread: the frame's handler publishes the linear estimate at once,
  /// the refined one follows from Tick() when the worker is done (live).
  kWorker,
};

/// handeyed's logic on an io::Bus (LCM on UDP, or a replayed log): joint states and images in,
/// stations out of pipeline::StationTaker, estimates out of pipeline::StationEstimator, and on
/// the bus estimate_t and conditioning_t after every station (and, with the worker, after
/// every refinement), status_t at status_rate_hz (bus clock) and on every change, command_t
/// obeyed. status_t, the state (stations) and calibration.json report the refined estimate;
/// the state is written atomically every save_every stations once refined, on save and on
/// Stop(). Handlers never throw: bad messages are counted by kind and logged at a limited rate.
/// Everything but the worker's refinement runs in the bus's HandleOne() and Tick(). In the
/// targetless mode the taker gives keyframes instead, the reconstruction (its own thread with
/// the worker, inline otherwise) turns them into stations in one unknown scale, and each new
/// set replaces the estimator's (StationEstimator::Revise) and is refined; only refined
/// estimates are published there.
class Daemon {
 public:
  /// Builds the chain and the front end from `config` (robot, camera, scene.chessboards[0],
  /// joint_states.channel, camera.channel, daemon). Throws handeye errors or
  /// std::invalid_argument naming what in the configuration cannot be used.
  Daemon(const io::Scenario& config, io::Bus* bus, std::string state_dir, Log* log,
         RefinementMode mode = RefinementMode::kInline);

  /// Loads the state directory (a damaged or foreign state file is moved aside with one log
  /// line and the daemon starts fresh), subscribes and publishes the first status.
  void Start();
  /// Periodic work: a finished refinement taken in and published, the next one started, the
  /// heartbeat on the bus clock. Call after every HandleOne.
  void Tick();
  /// A refinement is running or waiting to run (the main loop may then wait less for input).
  bool RefinementPending() const;
  /// Writes the state and calibration.json (the last state write's errors are logged, not
  /// thrown: the daemon keeps running on a full disk).
  void Save();
  /// Finishes the refinements in hand, publishes their estimate and the last status, then
  /// Save(): what SIGTERM, SIGINT and the end of a replay do.
  void Stop();

  const DaemonCounters& counters() const { return counters_; }
  const pipeline::StationTaker& taker() const { return taker_; }
  /// The targetless mode (daemon.mode, or auto without a target in the scene).
  bool targetless() const { return reconstruction_ != nullptr; }
  const pipeline::StationEstimator& estimator() const { return estimator_; }
  io::StatusMessage CurrentStatus() const;
  /// One line for systemd's STATUS=.
  std::string Summary() const;

  std::string state_path() const { return state_dir_ + "/state.json"; }
  std::string calibration_path() const { return state_dir_ + "/calibration.json"; }

 private:
  void OnJointState(const io::BusMessage& m);
  void OnImage(const io::BusMessage& m);
  void OnCommand(const io::BusMessage& m);
  bool StampTooFarAhead(int64_t stamp, const io::BusMessage& m, const char* what);
  void ProcessStations(std::chrono::steady_clock::time_point received);
  void OnStation(const core::Station& station, std::chrono::steady_clock::time_point received);
  void OnKeyframe(pipeline::Keyframe keyframe);
  // Targetless: a new reconstruction snapshot becomes the estimator's stations.
  void TakeReconstruction();
  void OnRefined(const pipeline::EstimatorUpdate& u);
  void StartRefinement();
  void PublishEstimate(const pipeline::EstimatorUpdate& u,
                       std::optional<std::chrono::steady_clock::time_point> received);
  void PublishStatus();
  void LoadState();

  io::Scenario config_;
  io::Bus* bus_;
  std::string state_dir_;
  Log* log_;
  bool known_scale_ = true;
  pipeline::StationTaker taker_;
  pipeline::StationEstimator estimator_;
  std::unique_ptr<RefinementWorker> worker_;  // null: RefinementMode::kInline
  std::unique_ptr<ReconstructionWorker> reconstruction_;  // targetless only
  ReconstructionSnapshot reconstructed_;  // the newest snapshot taken in (targetless)
  DaemonCounters counters_;
  bool paused_ = false;
  bool stopping_ = false;               // Stop() runs: refinements wait neither interval nor budget
  int64_t last_refinement_utime_ = -1;  // bus clock when the last worker refinement started
  CpuBudget refinement_budget_;          // daemon.background_cpu_fraction of the worker's core
  CpuBudget::Clock::time_point refinement_began_;
  int64_t last_request_id_ = -1;
  int64_t last_status_utime_ = 0;
  io::JointStateDecoder joint_decoder_;  // reused: joint states decode without allocating
  int64_t last_image_utime_ = -1;        // bus clock at the last image received; -1: none yet
  int64_t last_joint_state_utime_ = -1;  // the same for joint states
  bool status_sent_ = false;
  io::StatusMessage last_status_;
  int stations_since_save_ = 0;
  io::EstimateStatus last_estimate_status_ = io::EstimateStatus::kInitialising;
  std::vector<core::Station> new_stations_;  // reused between messages
  std::vector<pipeline::Keyframe> new_keyframes_;
  // Latency from an image's receipt to the estimate it produced, over the heartbeat period.
  int64_t latency_sum_us_ = 0;
  int64_t latency_count_ = 0;
  int64_t latency_max_us_ = 0;
  int64_t latency_mean_reported_us_ = 0;
  int64_t latency_max_reported_us_ = 0;
};

}  // namespace handeye::daemon
