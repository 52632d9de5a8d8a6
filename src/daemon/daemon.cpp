#include "daemon.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include "handeye/io/atomic_file.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/daemon_state.h"
#include "handeye/io/lcm_messages.h"

namespace handeye::daemon {
namespace {

int64_t Micros(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }

pipeline::StationPolicy MakeStationPolicy(const io::DaemonSettings& d) {
  pipeline::StationPolicy p;
  p.time_offset_us = Micros(d.time_offset_s);
  p.still_window_us = Micros(d.still_window_s);
  p.still_tolerance_rad = d.still_tolerance_rad;
  p.settle_us = Micros(d.settle_s);
  p.min_rotation_deg = d.min_rotation_deg;
  p.min_translation_m = d.min_translation_m;
  p.max_pending_frames = d.max_pending_frames;
  p.track_target = d.track_target;
  p.target_still_px = d.target_still_px;
  p.redetect_every_frames = d.redetect_every_frames;
  p.tracker.window_px = d.track_window_px;
  p.tracker.pyramid_levels = d.track_pyramid_levels;
  p.tracker.min_points_fraction = d.track_min_points_fraction;
  p.Validate();
  return p;
}

bool HasTarget(const io::Scenario& config) {
  return !config.scene.chessboards.empty() || !config.scene.apriltag_boards.empty();
}

bool Targetless(const io::Scenario& config) {
  return config.daemon.mode == "targetless" || (config.daemon.mode == "auto" && !HasTarget(config));
}

pipeline::StationTaker MakeTaker(const io::Scenario& config) {
  if (!Targetless(config)) {
    return pipeline::StationTaker(io::BuildChain(config.robot), pipeline::MakeTargetFrontEnd(config),
                                  MakeStationPolicy(config.daemon));
  }
  const io::DaemonSettings& d = config.daemon;
  pipeline::StationPolicy policy = MakeStationPolicy(d);
  policy.moving_keyframe_rotation_deg = d.keyframe_rotation_deg;
  policy.moving_keyframe_translation_m = d.keyframe_translation_m;
  policy.Validate();
  return pipeline::StationTaker(io::BuildChain(config.robot), pipeline::MakePointTrackerOptions(config), policy);
}

pipeline::EstimatorPolicy MakeEstimatorPolicy(const io::Scenario& config) {
  const io::DaemonSettings& d = config.daemon;
  pipeline::EstimatorPolicy p;
  if (Targetless(config)) {
    p.calibration.solver.known_scale = false;
    p.calibration.reconstructed_camera_poses = true;
    p.min_converged_stations = d.targetless_min_stations;
  }
  p.calibration.screening.enabled = d.screening;
  p.calibration.refinement.estimate_noise = d.estimate_noise;
  p.calibration.bounds.max_rotation_std_rad = d.max_rotation_sigma_deg * M_PI / 180.0;
  p.calibration.bounds.max_translation_std_fraction = d.max_translation_sigma_rel;
  p.degraded_after = d.degraded_after;
  p.auto_restart = d.auto_restart;
  p.max_stations = d.max_stations;
  p.advice.max_angle_rad = d.advice_max_angle_deg * M_PI / 180.0;
  p.Validate();
  return p;
}

}  // namespace

Daemon::Daemon(const io::Scenario& config, io::Bus* bus, std::string state_dir, Log* log,
               RefinementMode mode)
    : config_(config),
      bus_(bus),
      state_dir_(std::move(state_dir)),
      log_(log),
      known_scale_(!Targetless(config)),
      taker_(MakeTaker(config)),
      estimator_(config.setup, MakeEstimatorPolicy(config)) {
  if (mode == RefinementMode::kWorker) {
    worker_ = std::make_unique<RefinementWorker>(config.setup, estimator_.policy());
    refinement_budget_ = CpuBudget(config.daemon.background_cpu_fraction);
  }
  if (Targetless(config)) {
    if (config.setup == core::Setup::kEyeToHand) {
      throw std::invalid_argument(config.path + ": the targetless mode reconstructs the scene a moving "
                                  "camera sees: eye-in-hand only (eye-to-hand needs a target on "
                                  "the flange: daemon.mode target)");
    }
    if (config.daemon.auto_restart) {
      throw std::invalid_argument(config.path + ": daemon.auto_restart is for the target mode (the "
                                  "targetless stations are the reconstruction's, not kept apart)");
    }
    vision::ReconstructionOptions options;
    options.window_keyframes = config.daemon.reconstruction_window;
    // The estimator keeps max_stations; the reconstruction no more than that and its window.
    options.max_keyframes = config.daemon.max_stations + config.daemon.reconstruction_window;
    reconstruction_ = std::make_unique<ReconstructionWorker>(
        config.camera.model, options, config.daemon.max_stations,
        mode == RefinementMode::kWorker ? ReconstructionWorker::Threading::kThreaded
                                        : ReconstructionWorker::Threading::kInline,
        config.daemon.background_cpu_fraction);
  }
}

void Daemon::LoadState() {
  std::error_code ec;
  std::filesystem::create_directories(state_dir_, ec);
  if (ec) throw io::IoError("create directory", state_dir_, ec.value());
  const std::string path = state_path();
  if (!std::filesystem::exists(path)) {
    log_->Info("no state in " + state_dir_ + ": starting fresh");
    return;
  }
  try {
    const io::DaemonState state = io::ParseDaemonState(io::ReadTextFile(path), path);
    if (state.setup != config_.setup) {
      throw std::invalid_argument(path + ": the state is for another setup than the configuration");
    }
    if (state.metric == targetless()) {
      throw std::invalid_argument(path + (state.metric ? ": the state's camera poses are metric (the target mode)"
                                                       : ": the state's camera poses are up to scale (the targetless mode)") +
                                  ", the configuration is the " + (targetless() ? "targetless" : "target") + " mode");
    }
    counters_.estimates_published = state.estimates_published;
    estimator_.Restore(state.stations);
    log_->Info("restored " + std::to_string(state.stations.size()) + " stations from " + path);
  } catch (const std::exception& e) {
    // Moved aside, never deleted: a human may want to look at it.
    std::string aside = path + ".corrupt";
    for (int k = 1; std::filesystem::exists(aside); ++k) aside = path + ".corrupt." + std::to_string(k);
    std::filesystem::rename(path, aside, ec);
    log_->Error(std::string("state file unusable (") + e.what() + "); moved to " + aside +
                ", starting fresh");
    estimator_.Reset();
    counters_.estimates_published = 0;
  }
}

void Daemon::Start() {
  LoadState();
  bus_->Subscribe(config_.joint_states.channel,
                  [this](const io::BusMessage& m) { OnJointState(m); });
  bus_->Subscribe(config_.camera.channel, [this](const io::BusMessage& m) { OnImage(m); });
  bus_->Subscribe(config_.daemon.command_channel, [this](const io::BusMessage& m) { OnCommand(m); });
  if (!estimator_.stations().empty()) PublishEstimate(estimator_.refined(), std::nullopt);
  PublishStatus();
}

void Daemon::OnJointState(const io::BusMessage& m) {
  ++counters_.joint_states_received;
  last_joint_state_utime_ = m.utime;
  if (joint_decoder_.Decode(m.data, m.size) != io::DecodeStatus::kOk) {
    ++counters_.rejected_decode;
    log_->Repeated("undecodable joint states", m.channel + ": " + joint_decoder_.message(),
                   m.utime);
    return;
  }
  const robot::JointState& js = joint_decoder_.value();
  if (StampTooFarAhead(js.utime, m, "joint states")) return;
  if (taker_.AddJointState(js) != robot::JointRejection::kNone) {
    ++counters_.rejected_invalid;
    log_->Repeated("invalid joint states", m.channel + ": " + taker_.LastJointRejection(), m.utime);
    return;
  }
  ProcessStations(std::chrono::steady_clock::now());
}

void Daemon::OnImage(const io::BusMessage& m) {
  const auto received = std::chrono::steady_clock::now();
  ++counters_.frames_received;
  last_image_utime_ = m.utime;
  const io::DecodeResult<vision::EncodedImage> image = io::DecodeImage(m.data, m.size);
  if (!image.ok()) {
    const bool malformed = image.status == io::DecodeStatus::kMalformed;
    ++(malformed ? counters_.rejected_decode : counters_.rejected_invalid);
    log_->Repeated(malformed ? "undecodable images" : "invalid images", m.channel + ": " + image.message,
                   m.utime);
    return;
  }
  if (StampTooFarAhead(image.value.utime + Micros(config_.daemon.time_offset_s), m, "images")) {
    return;
  }
  const vision::CameraModel& camera = config_.camera.model;
  if (image.value.width != camera.width || image.value.height != camera.height) {
    // The intrinsics are those of one image size; nothing else can be measured with them.
    ++counters_.rejected_invalid;
    log_->Repeated("images of another size",
                   m.channel + ": " + std::to_string(image.value.width) + "x" +
                       std::to_string(image.value.height) + " image, the camera's are " +
                       std::to_string(camera.width) + "x" + std::to_string(camera.height),
                   m.utime);
    return;
  }
  const int64_t out_of_order = taker_.counters().frames_out_of_order;
  taker_.AddImage(image.value);
  if (taker_.counters().frames_out_of_order != out_of_order) {
    ++counters_.rejected_invalid;
    log_->Repeated("images out of order", m.channel + ": image stamp " +
                                              std::to_string(image.value.utime) +
                                              " not after the previous one", m.utime);
    return;
  }
  ProcessStations(received);
}

// A stamp far ahead of the bus clock (a corrupted or misconfigured clock) would pass every
// check and then make every true message after it look like time going backwards: refused.
bool Daemon::StampTooFarAhead(int64_t stamp, const io::BusMessage& m, const char* what) {
  const int64_t ahead = stamp - m.utime;
  if (ahead <= Micros(config_.daemon.max_stamp_ahead_s)) return false;
  ++counters_.rejected_invalid;
  log_->Repeated(std::string(what) + " stamped ahead", m.channel + ": stamp " +
                     std::to_string(stamp) + " is " + std::to_string(ahead / 1000) +
                     " ms ahead of the bus clock (at most daemon.max_stamp_ahead_s)",
                 m.utime);
  return true;
}

void Daemon::OnCommand(const io::BusMessage& m) {
  const io::DecodeResult<io::CommandMessage> c = io::DecodeCommand(m.data, m.size);
  if (!c.ok()) {
    ++(c.status == io::DecodeStatus::kMalformed ? counters_.rejected_decode
                                                 : counters_.rejected_invalid);
    log_->Repeated("bad commands", m.channel + ": " + c.message, m.utime);
    return;
  }
  ++counters_.commands_received;
  switch (c.value.command) {
    case io::CommandMessage::Command::kReset:
      estimator_.Reset();
      taker_.Restart();
      if (reconstruction_) {
        reconstruction_->Reset();
        reconstructed_ = ReconstructionSnapshot{};
      }
      last_estimate_status_ = io::EstimateStatus::kInitialising;
      Save();
      break;
    case io::CommandMessage::Command::kSave:
      Save();
      break;
    case io::CommandMessage::Command::kPause:
      paused_ = true;
      break;
    case io::CommandMessage::Command::kResume:
      paused_ = false;
      break;
  }
  last_request_id_ = c.value.request_id;
  log_->Info(std::string("command ") + io::ToString(c.value.command) + " (request " +
             std::to_string(c.value.request_id) + ") done");
  PublishStatus();
}

void Daemon::ProcessStations(std::chrono::steady_clock::time_point received) {
  new_stations_.clear();
  new_keyframes_.clear();
  taker_.Process(&new_stations_, &new_keyframes_);
  for (const core::Station& s : new_stations_) OnStation(s, received);
  for (pipeline::Keyframe& k : new_keyframes_) OnKeyframe(std::move(k));
}

void Daemon::OnKeyframe(pipeline::Keyframe keyframe) {
  if (paused_) {
    ++counters_.stations_paused;
    return;
  }
  reconstruction_->Submit(std::move(keyframe));
  if (!worker_) TakeReconstruction();
}

void Daemon::TakeReconstruction() {
  std::optional<ReconstructionSnapshot> snapshot = reconstruction_->TakeSnapshot();
  if (!snapshot) return;
  const bool changed = snapshot->stations.size() != reconstructed_.stations.size() ||
                       snapshot->segments != reconstructed_.segments;
  reconstructed_ = std::move(*snapshot);
  if (reconstructed_.stations.empty()) {
    if (changed) PublishStatus();
    return;
  }
  ++stations_since_save_;
  estimator_.Revise(reconstructed_.stations, reconstructed_.covariances);
  if (!worker_) {
    const pipeline::RefinementJob job = estimator_.Job();
    const pipeline::EstimatorUpdate& u = estimator_.Accept(job, pipeline::StationEstimator::Refine(job, config_.setup, estimator_.policy()));
    PublishEstimate(u, std::nullopt);
    OnRefined(u);
    return;
  }
  StartRefinement();
}

void Daemon::OnStation(const core::Station& station,
                       std::chrono::steady_clock::time_point received) {
  if (paused_) {
    ++counters_.stations_paused;
    return;
  }
  ++stations_since_save_;
  if (!worker_) {
    const pipeline::EstimatorUpdate& u = estimator_.Add(station);
    PublishEstimate(u, received);
    OnRefined(u);
    return;
  }
  PublishEstimate(estimator_.AddQuick(station), received);
  StartRefinement();
}

void Daemon::StartRefinement() {
  if (!worker_ || worker_->Busy() || !estimator_.RefinementPending()) return;
  // At most one refinement per refinement_interval_s of bus time: the stations taken
  // meanwhile wait for the next (Stop does not wait).
  const int64_t now = bus_->NowUtime();
  if (!stopping_ && last_refinement_utime_ >= 0 && now >= last_refinement_utime_ &&
      now - last_refinement_utime_ < Micros(config_.daemon.refinement_interval_s)) {
    return;
  }
  // Nor more of the worker's core than background_cpu_fraction over time (steady clock: the
  // machine's time, whatever the bus's).
  const CpuBudget::Clock::time_point began = CpuBudget::Clock::now();
  if (!stopping_ && !refinement_budget_.Allows(began)) return;
  refinement_began_ = began;
  last_refinement_utime_ = now;
  worker_->Submit(estimator_.Job());
}

bool Daemon::RefinementPending() const {
  return worker_ && (worker_->Busy() || estimator_.RefinementPending() ||
                     (reconstruction_ && reconstruction_->Busy()));
}

// A refined update: logged, published (the worker's; the inline one was published with its
// station), the status on a change, the state every save_every stations.
void Daemon::OnRefined(const pipeline::EstimatorUpdate& u) {
  const core::HandEyeSolution& sol = u.calibration.solution;
  std::ostringstream line;
  line << "station " << u.stations << " at utime " << u.utime << ": " << io::ToString(u.status)
       << " (" << u.calibration.method << ", " << u.calibration.used.size() << " used, "
       << u.calibration.rejected.size() << " rejected)";
  if (reconstruction_ && u.calibration.refined) {
    // What the targetless status test judges (core::CalibrateStations).
    const core::RefinementResult& f = u.calibration.refinement;
    line << "; reconstruction misfit " << f.correlated_variance_factor << " over "
         << f.correlated_stations << " covered";
  }
  if (!u.note.empty()) line << "; " << u.note;
  log_->Info(line.str());
  if (u.status != last_estimate_status_) {
    log_->Info(std::string("status ") + io::ToString(last_estimate_status_) + " -> " +
               io::ToString(u.status) + ": " + sol.message);
  }
  if (worker_) PublishEstimate(u, std::nullopt);
  if (stations_since_save_ >= config_.daemon.save_every) Save();
  if (u.status != last_estimate_status_) {
    last_estimate_status_ = u.status;
    PublishStatus();
  }
}

// `received`: the receipt of the frame that closed the station, for the latency figures of
// status_t (none for a refinement that follows).
void Daemon::PublishEstimate(const pipeline::EstimatorUpdate& u,
                             std::optional<std::chrono::steady_clock::time_point> received) {
  const core::HandEyeSolution& sol = u.calibration.solution;
  const int64_t sequence = ++counters_.estimates_published;
  io::EstimateMessage e =
      io::MakeEstimateMessage(u.calibration, config_.setup, known_scale_, u.status);
  e.utime = u.utime;
  e.sequence = sequence;
  io::ConditioningMessage c = io::MakeConditioningMessage(sol, known_scale_);
  if (u.advice.useful) {
    c.next_rotation_axis_ee = u.advice.axis_ee;
    c.next_rotation_angle_rad = u.advice.angle_rad;
  }
  c.utime = u.utime;
  c.sequence = sequence;
  const std::vector<uint8_t> eb = io::EncodeEstimate(e);
  const std::vector<uint8_t> cb = io::EncodeConditioning(c);
  bus_->Publish(config_.daemon.estimate_channel, eb.data(), eb.size(), bus_->NowUtime());
  bus_->Publish(config_.daemon.conditioning_channel, cb.data(), cb.size(), bus_->NowUtime());
  if (!received) return;
  const int64_t latency_us = std::chrono::duration_cast<std::chrono::microseconds>(
                                 std::chrono::steady_clock::now() - *received)
                                 .count();
  latency_sum_us_ += latency_us;
  ++latency_count_;
  latency_max_us_ = std::max(latency_max_us_, latency_us);
}

io::StatusMessage Daemon::CurrentStatus() const {
  const pipeline::StationTakerCounters& t = taker_.counters();
  io::StatusMessage s;
  s.utime = bus_->NowUtime();
  s.frames_received = counters_.frames_received;
  s.joint_states_received = counters_.joint_states_received;
  const io::QueueStats images = bus_->Queue(config_.camera.channel);
  const io::QueueStats joints = bus_->Queue(config_.joint_states.channel);
  s.frames_dropped = t.frames_dropped + images.dropped;
  s.joint_states_dropped = joints.dropped;
  s.rejected_decode = counters_.rejected_decode;
  s.rejected_invalid = counters_.rejected_invalid;
  s.rejected_no_pose = t.frames_no_pose;
  s.target_not_found = t.target_not_found;
  const pipeline::EstimatorUpdate& u = estimator_.refined();
  s.stations = static_cast<int32_t>(estimator_.stations().size());
  s.stations_rejected = static_cast<int32_t>(u.calibration.rejected.size());
  s.estimate_status = u.status;
  s.note = !u.note.empty() ? u.note
           : u.status == io::EstimateStatus::kConverged ? std::string()
                                                        : u.calibration.solution.message;
  // An input that has gone quiet while the other still flows (a camera that stopped, a robot
  // driver that died) comes first: nothing new can be measured until it is back.
  const int64_t quiet_us = Micros(config_.daemon.input_timeout_s);
  auto silent = [&](int64_t last, int64_t other, const char* what) {
    if (last < 0 || other < 0 || s.utime - last <= quiet_us || s.utime - other > quiet_us) return;
    char text[96];
    std::snprintf(text, sizeof(text), "no %s for %.1f s", what,
                  static_cast<double>(s.utime - last) * 1e-6);
    s.note = s.note.empty() ? std::string(text) : std::string(text) + "; " + s.note;
  };
  silent(last_image_utime_, last_joint_state_utime_, "image");
  silent(last_joint_state_utime_, last_image_utime_, "joint state");
  const std::optional<bool> found = taker_.LastObservationFound();
  s.tracker_state = !found ? io::StatusMessage::Tracker::kIdle
                    : *found ? io::StatusMessage::Tracker::kTracking
                             : io::StatusMessage::Tracker::kLost;
  s.paused = paused_;
  s.last_request_id = last_request_id_;
  s.image_queue_depth = images.depth + taker_.PendingFrames();
  s.station_queue_depth = RefinementPending() ? 1 : 0;  // stations waiting for their refinement
  s.latency_mean_us = latency_mean_reported_us_;
  s.latency_max_us = latency_max_reported_us_;
  s.frames_tracked = t.frames_tracked;
  s.tracking_lost = t.tracking_lost;
  s.target_moving = t.target_moving;
  if (reconstruction_) {
    s.keyframes = t.keyframes;
    s.tracks = taker_.LastTrackCount();
    s.segments = reconstructed_.segments;
    s.segments_used = reconstructed_.segments_used;
    s.segment_reasons = reconstructed_.segment_reasons;
    std::vector<std::string> notes = reconstructed_.notes;
    if (const int64_t dropped = reconstruction_->dropped(); dropped > 0) {
      notes.push_back(std::to_string(dropped) + " keyframes dropped: the reconstruction fell behind");
    }
    for (const std::string& n : notes) s.note = s.note.empty() ? n : s.note + "; " + n;
  }
  return s;
}

void Daemon::PublishStatus() {
  if (latency_count_ > 0) {
    latency_mean_reported_us_ = latency_sum_us_ / latency_count_;
    latency_max_reported_us_ = latency_max_us_;
    latency_sum_us_ = latency_count_ = latency_max_us_ = 0;
  }
  const io::StatusMessage s = CurrentStatus();
  const std::vector<uint8_t> b = io::EncodeStatus(s);
  bus_->Publish(config_.daemon.status_channel, b.data(), b.size(), bus_->NowUtime());
  last_status_utime_ = s.utime;
  status_sent_ = true;
  last_status_ = s;
}

void Daemon::Tick() {
  if (reconstruction_ && worker_) TakeReconstruction();
  if (worker_) {
    if (std::optional<RefinementWorker::Result> r = worker_->TakeResult()) {
      // A refinement begun before a reset or restart is of no use any more.
      const bool current = r->job.generation == estimator_.generation();
      refinement_budget_.Spent(refinement_began_, r->cpu_seconds);
      const pipeline::EstimatorUpdate& u = estimator_.Accept(r->job, std::move(r->outcome));
      if (current) OnRefined(u);
    }
    StartRefinement();
  }
  const int64_t period_us = Micros(1.0 / config_.daemon.status_rate_hz);
  if (!status_sent_ || bus_->NowUtime() - last_status_utime_ >= period_us ||
      bus_->NowUtime() < last_status_utime_) {
    PublishStatus();
  }
}

void Daemon::Save() {
  io::DaemonState state;
  state.setup = config_.setup;
  state.metric = !targetless();
  state.stations = estimator_.stations();
  state.estimates_published = counters_.estimates_published;
  const pipeline::EstimatorUpdate& u = estimator_.refined();
  try {
    io::WriteFileAtomically(state_path(), io::DaemonStateToJson(state));
    io::WriteFileAtomically(
        calibration_path(),
        io::ToJson(io::MakeCalibrationReport(u.calibration, u.calibration.solution,
                                             u.calibration.method, config_.setup, known_scale_,
                                             static_cast<int64_t>(state.stations.size()),
                                             config_.daemon.estimate_noise)));
    ++counters_.state_writes;
    stations_since_save_ = 0;
  } catch (const std::exception& e) {
    log_->Error(std::string("cannot save the state: ") + e.what());
  }
}

void Daemon::Stop() {
  stopping_ = true;
  if (reconstruction_ && worker_) {
    // A covariance update the budget holds back runs now, and its snapshot is taken in
    // (and refined below) even when no refinement is pending any more.
    reconstruction_->Settle();
    Tick();
  }
  while (RefinementPending()) {
    if (reconstruction_) reconstruction_->Settle();
    worker_->Wait();
    Tick();
  }
  PublishStatus();
  Save();
}

std::string Daemon::Summary() const {
  const pipeline::EstimatorUpdate& u = estimator_.refined();
  std::ostringstream os;
  os << io::ToString(u.status) << ", " << estimator_.stations().size() << " stations, "
     << counters_.frames_received << " frames";
  if (paused_) os << ", paused";
  return os.str();
}

}  // namespace handeye::daemon
