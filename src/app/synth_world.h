#pragma once

#include <cstdint>
#include <string>

#include "handeye/io/scenario_file.h"

namespace handeye::app {

/// What SynthesizeWorld wrote.
struct SynthSummary {
  std::string log_path;    ///< DIR/synth.lcm
  std::string truth_path;  ///< DIR/truth.json
  double duration_s = 0.0;
  int64_t joint_states = 0;    ///< joint_state_t messages in the log
  int64_t images = 0;          ///< image_t messages in the log
  int64_t dropped_frames = 0;  ///< frames rendered but lost, as the scenario asks
  int waypoints = 0;
  int redraws = 0;             ///< preset stations redrawn (unreachable or out of view)
  double render_ms_median = 0.0;  ///< wall time per rendered frame (informational)
};

/// The first robot-clock stamp of a synthetic log, microseconds (a fixed date, so that logs
/// are reproducible byte for byte).
constexpr int64_t kSynthStartUtime = 1'765'000'000'000'000;

/// Simulates the scenario's robot carrying (or facing) its camera and writes DIR/synth.lcm
/// (joint_state_t and image_t events in time order, images rendered and encoded as the
/// scenario says) and DIR/truth.json (true X, the scene frame, every frame's true stamp,
/// joints and poses, the rest intervals, and the scenario text). Deterministic in
/// scenario.seed: the same scenario gives the same bytes.
/// Throws io::InputError for a scenario that does not fit its robot (joint counts, limits;
/// see io::ResolveTrajectory), std::invalid_argument for a log that would exceed an hour of
/// frames or 3.6 million joint states, robot::KinematicsError for a bad URDF,
/// io::InputError for a preset without reachable views or a home that does not see the
/// scene (see PlanMotion), io::IoError when the output cannot be written (files are written to temporaries
/// first and renamed, so a failure leaves no half-written output).
SynthSummary SynthesizeWorld(const io::Scenario& scenario, const std::string& out_dir);

}  // namespace handeye::app
