// `handeye monitor`: what handeyed publishes, one line per estimate, for the person at the
// robot. It reads the live bus (or a log handeyed recorded) and never publishes anything.

#include <cmath>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include <Eigen/Geometry>

#include "commands.h"
#include "handeye/core/lie.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/lcm_bus.h"
#include "handeye/io/lcm_outputs.h"

namespace handeye::app {

namespace {

volatile std::sig_atomic_t g_monitor_stop = 0;
extern "C" void OnMonitorSignal(int) { g_monitor_stop = 1; }

struct MonitorArgs {
  std::string lcm_url = io::kDefaultLcmUrl;
  std::string log;
  std::string truth;
  std::string estimate_channel = "HANDEYE_ESTIMATE";
  std::string conditioning_channel = "HANDEYE_CONDITIONING";
  std::string status_channel = "HANDEYE_STATUS";
  int64_t count = 0;
  double timeout_s = 0.0;
};

std::string Format(const char* format, double a) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), format, a);
  return buffer;
}

std::string Vector(const Eigen::Vector3d& v, const char* format) {
  return "[" + Format(format, v.x()) + " " + Format(format, v.y()) + " " + Format(format, v.z()) +
         "]";
}

// sqrt of the trace of a 3x3 block of the covariance: the 1-sigma the status bounds judge.
double BlockSigma(const core::Matrix6d& covariance, int first) {
  return std::sqrt(covariance.block<3, 3>(first, first).trace());
}

std::string Missing(const io::ConditioningMessage& c) {
  std::string out;
  auto add = [&out](const std::string& what) { out += (out.empty() ? "" : ", ") + what; };
  if (c.rotation_observability != io::ObservableCode::kFull) add("rotation");
  if (c.translation_observability == io::ObservableCode::kLine) {
    add("translation along " + Vector(c.free_axis, "%.2f"));
  } else if (c.translation_observability == io::ObservableCode::kNone) {
    add("translation");
  }
  if (c.scale_observability != io::ObservableCode::kFull) add("scale");
  return out.empty() ? "nothing" : out;
}

std::string NextMotion(const io::ConditioningMessage& c) {
  return "  next: " + Format("%.0f", c.next_rotation_angle_rad * 180.0 / M_PI) +
         " deg about ee " + Vector(c.next_rotation_axis_ee, "%.2f");
}

// Seconds since `origin_utime`, the first message the monitor saw.
std::string Stamp(int64_t utime, int64_t origin_utime) {
  return Format("t=%8.3f s", static_cast<double>(utime - origin_utime) * 1e-6);
}

// One estimate, with its conditioning when it arrived (same sequence).
std::string EstimateLine(const io::EstimateMessage& e, const io::ConditioningMessage* c,
                         const std::optional<Eigen::Isometry3d>& truth, int64_t origin_utime) {
  const bool in_hand = e.setup == core::Setup::kEyeInHand;
  Eigen::Quaterniond q(e.X.linear());
  if (q.w() < 0.0) q.coeffs() *= -1.0;
  std::string line = Stamp(e.utime, origin_utime) + " #" +
                     std::to_string(e.sequence) + " " + io::ToString(e.status) + " (" +
                     (e.solver == io::EstimateSolver::kRefined ? "refined" : "linear") + "), " +
                     std::to_string(e.stations_used) + " stations used";
  if (e.stations_rejected > 0) line += " (" + std::to_string(e.stations_rejected) + " rejected)";
  if (e.status == io::EstimateStatus::kInitialising) {
    line += "  X not determined yet";
    if (c != nullptr && c->next_rotation_angle_rad > 0.0) line += NextMotion(*c);
    return line;
  }
  line += std::string(in_hand ? "  T_ee_cam" : "  T_base_cam") + " t " +
          Vector(e.X.translation() * 1000.0, "%.2f") + " mm q_xyzw " +
          "[" + Format("%.4f", q.x()) + " " + Format("%.4f", q.y()) + " " + Format("%.4f", q.z()) +
          " " + Format("%.4f", q.w()) + "]";
  const double sr = BlockSigma(e.covariance, 0);
  const double st = BlockSigma(e.covariance, 3);
  line += "  sigma " + (std::isfinite(sr) ? Format("%.3f", sr * 180.0 / M_PI) + " deg" : "-") +
          " " + (std::isfinite(st) ? Format("%.2f", st * 1000.0) + " mm" : "-");
  if (!e.scale_known) {
    line += "  scale " + (std::isfinite(e.scale) ? Format("%.6g", e.scale) : std::string("-")) +
            (std::isfinite(e.scale_stddev) ? " +- " + Format("%.2g", e.scale_stddev) : std::string()) +
            " m/unit";
  }
  if (c != nullptr) {
    line += "  missing: " + Missing(*c);
    if (c->next_rotation_angle_rad > 0.0) line += NextMotion(*c);
  }
  if (truth) {
    const double rot = core::RotationAngle(truth->linear().transpose() * e.X.linear());
    const double trans = (truth->translation() - e.X.translation()).norm();
    line += "  vs truth " + Format("%.3f", rot * 180.0 / M_PI) + " deg " +
            Format("%.2f", trans * 1000.0) + " mm";
  }
  return line;
}

std::string StatusLine(const io::StatusMessage& s, int64_t origin_utime) {
  std::string line = Stamp(s.utime, origin_utime) + " status " +
                     io::ToString(s.estimate_status) + ", " + std::to_string(s.stations) +
                     " stations, " + std::to_string(s.frames_received) + " frames (" +
                     std::to_string(s.frames_dropped) + " dropped), rejected: " +
                     std::to_string(s.rejected_decode) + " undecodable, " +
                     std::to_string(s.rejected_invalid) + " invalid, " +
                     std::to_string(s.rejected_no_pose) + " without a pose, " +
                     std::to_string(s.target_not_found) + " still periods without the target";
  if (s.frames_tracked > 0 || s.tracking_lost > 0) {
    line += "; tracked in " + std::to_string(s.frames_tracked) + " frames, lost in " +
            std::to_string(s.tracking_lost);
    if (s.target_moving > 0) line += ", target moving in " + std::to_string(s.target_moving);
  }
  if (s.keyframes > 0 || s.segments > 0) {
    line += "; targetless: " + std::to_string(s.keyframes) + " keyframes, " + std::to_string(s.tracks) +
            " tracks, " + std::to_string(s.segments) + " segment(s)";
    line += ", " + std::to_string(s.segments_used) + " used";
    if (!s.segment_reasons.empty() && s.segments > 1) line += " (the last began: " + s.segment_reasons.back() + ")";
  }
  if (s.paused) line += ", paused";
  if (!s.note.empty()) line += "; " + s.note;
  return line;
}

class Monitor {
 public:
  Monitor(const MonitorArgs& args, std::optional<Eigen::Isometry3d> truth)
      : args_(args), truth_(std::move(truth)) {}

  void Attach(io::Bus* bus) {
    bus->Subscribe(args_.estimate_channel, [this](const io::BusMessage& m) { OnEstimate(m); });
    bus->Subscribe(args_.conditioning_channel,
                   [this](const io::BusMessage& m) { OnConditioning(m); });
    bus->Subscribe(args_.status_channel, [this](const io::BusMessage& m) { OnStatus(m); });
  }

  // Prints the estimate still waiting for its conditioning.
  void Flush() {
    if (pending_) {
      std::cout << EstimateLine(*pending_, nullptr, truth_, origin_utime_) << "\n" << std::flush;
    }
    pending_.reset();
  }

  bool Done() const { return args_.count > 0 && estimates_ >= args_.count; }
  int64_t estimates() const { return estimates_; }
  int64_t undecodable() const { return undecodable_; }
  const std::optional<io::EstimateMessage>& last() const { return last_; }

 private:
  void OnEstimate(const io::BusMessage& m) {
    const io::DecodeResult<io::EstimateMessage> r = io::DecodeEstimate(m.data, m.size);
    if (r.status != io::DecodeStatus::kOk) return Refuse(m.channel, r.message);
    SetOrigin(r.value.utime);
    Flush();
    pending_ = r.value;
    last_ = r.value;
    ++estimates_;
  }

  void OnConditioning(const io::BusMessage& m) {
    const io::DecodeResult<io::ConditioningMessage> r = io::DecodeConditioning(m.data, m.size);
    if (r.status != io::DecodeStatus::kOk) return Refuse(m.channel, r.message);
    if (pending_ && pending_->sequence == r.value.sequence) {
      std::cout << EstimateLine(*pending_, &r.value, truth_, origin_utime_) << "\n"
                << std::flush;
      pending_.reset();
    }
  }

  void OnStatus(const io::BusMessage& m) {
    const io::DecodeResult<io::StatusMessage> r = io::DecodeStatus(m.data, m.size);
    if (r.status != io::DecodeStatus::kOk) return Refuse(m.channel, r.message);
    const io::StatusMessage& s = r.value;
    SetOrigin(s.utime);
    // Heartbeats repeat; a line when what a person acts on changed.
    const bool changed = !last_status_ || last_status_->estimate_status != s.estimate_status ||
                         last_status_->note != s.note || last_status_->paused != s.paused;
    if (changed) std::cout << StatusLine(s, origin_utime_) << "\n" << std::flush;
    last_status_ = s;
  }

  void SetOrigin(int64_t utime) {
    if (!origin_set_) origin_utime_ = utime;
    origin_set_ = true;
  }

  void Refuse(const std::string& channel, const std::string& why) {
    if (undecodable_++ == 0) {
      std::cerr << "handeye monitor: " << channel << ": " << why
                << " (further undecodable messages are counted, not printed)\n";
    }
  }

  MonitorArgs args_;
  std::optional<Eigen::Isometry3d> truth_;
  std::optional<io::EstimateMessage> pending_;
  std::optional<io::EstimateMessage> last_;
  std::optional<io::StatusMessage> last_status_;
  int64_t estimates_ = 0;
  int64_t undecodable_ = 0;
  int64_t origin_utime_ = 0;
  bool origin_set_ = false;
};

int RunMonitor(const MonitorArgs& args) {
  std::optional<Eigen::Isometry3d> truth;
  if (!args.truth.empty()) {
    truth = io::ParseCalibrationJson(io::ReadTextFile(args.truth), args.truth).X;
  }
  std::unique_ptr<io::Bus> bus;
  if (!args.log.empty()) {
    bus = std::make_unique<io::LogReplayBus>(args.log);
  } else {
    bus = std::make_unique<io::LcmBus>(args.lcm_url);
  }
  Monitor monitor(args, truth);
  monitor.Attach(bus.get());
  std::signal(SIGINT, OnMonitorSignal);
  std::signal(SIGTERM, OnMonitorSignal);
  if (args.log.empty()) {
    std::cerr << "handeye monitor: listening on " << args.lcm_url << " (" << args.estimate_channel
              << ", " << args.conditioning_channel << ", " << args.status_channel << ")\n";
  }
  const int64_t timeout_us = static_cast<int64_t>(args.timeout_s * 1e6);
  int64_t idle_us = 0;
  while (g_monitor_stop == 0 && !monitor.Done()) {
    const int handled = bus->HandleOne(100);
    if (handled < 0) break;  // the log is exhausted
    idle_us = handled > 0 ? 0 : idle_us + 100'000;
    if (timeout_us > 0 && idle_us >= timeout_us) break;
  }
  monitor.Flush();
  std::cout << "handeye monitor: " << monitor.estimates() << " estimates";
  if (monitor.undecodable() > 0) std::cout << ", " << monitor.undecodable() << " undecodable";
  if (monitor.last()) {
    std::cout << "; last: " << io::ToString(monitor.last()->status) << " with "
              << monitor.last()->stations_used << " stations";
  }
  std::cout << "\n";
  return monitor.estimates() > 0 ? kExitFull : kExitPartial;
}

}  // namespace

void AddMonitorCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<MonitorArgs>();
  CLI::App* cmd = app.add_subcommand(
      "monitor", "Print handeyed's estimates as they are published: status, X, sigma, stations, "
                 "what is missing, the advised next motion.");
  cmd->add_option("--lcm-url", args->lcm_url, "LCM URL to listen on")->capture_default_str();
  cmd->add_option("--log", args->log, "read a log handeyed recorded (--record) instead of the bus")
      ->check(CLI::ExistingFile);
  cmd->add_option("--truth", args->truth,
                  "ground truth JSON (as handeye synth writes): print the error of each estimate")
      ->check(CLI::ExistingFile);
  cmd->add_option("--estimate-channel", args->estimate_channel)->capture_default_str();
  cmd->add_option("--conditioning-channel", args->conditioning_channel)->capture_default_str();
  cmd->add_option("--status-channel", args->status_channel)->capture_default_str();
  cmd->add_option("--count", args->count, "stop after this many estimates (0: never)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--timeout", args->timeout_s,
                  "stop after this many seconds without a message (0: never)")
      ->check(CLI::NonNegativeNumber);
  SetCommandRun(cmd, exit_code, [args]() { return RunMonitor(*args); });
}

}  // namespace handeye::app
