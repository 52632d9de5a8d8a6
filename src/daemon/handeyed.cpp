#include "handeyed.h"

#include <csignal>
#include <map>
#include <chrono>
#include <exception>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "daemon.h"
#include "daemon_log.h"
#include "frame_capture.h"
#include "handeye/core/error.h"
#include "handeye/io/lcm_bus.h"
#include "handeye/io/scenario_file.h"
#include "systemd_notify.h"

#ifndef HANDEYE_VERSION
#define HANDEYE_VERSION "unknown"
#endif

namespace handeye::daemon {
namespace {

volatile std::sig_atomic_t g_stop_signal = 0;

extern "C" void OnStopSignal(int signal) { g_stop_signal = signal; }

struct Arguments {
  std::string config;
  std::string lcm_url = io::kDefaultLcmUrl;
  std::string state_dir;
  std::string replay;
  std::string record;
};

// The live image source of daemon.image_source (video:FILE or v4l2:DEVICE), opened and
// checked against the camera section before anything runs.
std::unique_ptr<vision::VideoSource> OpenImageSource(const io::Scenario& config) {
  auto source = std::make_unique<vision::VideoSource>(
      vision::VideoSourceSpec::Parse(config.daemon.image_source));
  const vision::CameraModel& model = config.camera.model;
  if (source->width() != model.width || source->height() != model.height) {
    throw Error(ErrorKind::kBadInput,
                config.daemon.image_source + ": " + std::to_string(source->width()) + "x" +
                    std::to_string(source->height()) + " frames, but the camera section is " +
                    std::to_string(model.width) + "x" + std::to_string(model.height));
  }
  return source;
}

// Runs the daemon on the bus until a stop signal or the end of a replay.
int Run(const Arguments& args) {
  const io::Scenario config = io::ReadScenarioFile(args.config, io::ScenarioUse::kConfiguration);
  Log log(&std::cerr, Log::ParseLevel(config.daemon.log_level));
  const std::string state_dir = args.state_dir.empty() ? config.daemon.state_dir : args.state_dir;

  std::unique_ptr<io::Bus> bus;
  io::LogReplayBus* replay = nullptr;
  io::QueuedLcmBus* live = nullptr;
  std::unique_ptr<vision::VideoSource> source;
  if (!args.replay.empty()) {
    io::LogReplayOptions ro;
    ro.record_path = args.record;
    auto r = std::make_unique<io::LogReplayBus>(args.replay, ro);
    replay = r.get();
    bus = std::move(r);
    // A file that is not a log replays as nothing; say so rather than end "initialising".
    const io::LogReader& reader = replay->reader();
    if (reader.size() == 0) log.Warning(args.replay + ": no LCM events in the file");
    if (!reader.defects().empty()) {
      log.Warning(args.replay + ": " + std::to_string(reader.defects().size()) +
                  " stretch(es) of garbage or truncated data skipped (" +
                  std::to_string(reader.size()) + " events read)");
    }
  } else {
    if (!args.record.empty()) {
      throw Error(ErrorKind::kBadOption, "--record needs --replay (record a live run with lcm-logger)");
    }
    auto queued = std::make_unique<io::QueuedLcmBus>(
        args.lcm_url,
        std::map<std::string, size_t>{
            {config.joint_states.channel, static_cast<size_t>(config.daemon.joint_state_queue)},
            {config.camera.channel, static_cast<size_t>(config.daemon.image_queue)}});
    live = queued.get();
    bus = std::move(queued);
    if (config.daemon.image_source != "lcm") source = OpenImageSource(config);
  }
  if (replay && config.daemon.image_source != "lcm") {
    log.Info("daemon.image_source " + config.daemon.image_source +
             " not used: a replay takes its images from the log");
  }

  // A replay refines each station before it goes on (deterministic, one estimate per
  // station); live, the refinement runs beside the main loop.
  Daemon daemon(config, bus.get(), state_dir, &log,
                replay ? RefinementMode::kInline : RefinementMode::kWorker);
  std::signal(SIGTERM, OnStopSignal);
  std::signal(SIGINT, OnStopSignal);
  daemon.Start();
  // Frames grabbed here join the camera channel's queue once the daemon has subscribed to it.
  std::unique_ptr<FrameCapture> capture;
  if (source) capture = std::make_unique<FrameCapture>(std::move(source), live, config.camera.channel);
  SystemdNotifier notifier;
  notifier.Notify("READY=1\nSTATUS=" + daemon.Summary());
  log.Info(std::string("running: ") + (replay ? "replaying " + args.replay : "on " + args.lcm_url) +
           ", state in " + state_dir);

  using Clock = std::chrono::steady_clock;
  const auto ping_every = std::chrono::microseconds(notifier.watchdog_usec() / 2);
  auto last_ping = Clock::now();
  while (g_stop_signal == 0) {
    int handled = 0;
    try {
      // While a refinement runs, the loop comes back soon to publish it.
      handled = bus->HandleOne(replay ? 0 : daemon.RefinementPending() ? 2 : 100);
    } catch (const io::BusError&) {
      if (g_stop_signal != 0) break;  // the signal interrupted the wait
      throw;
    }
    if (handled < 0) break;  // the replay is over
    daemon.Tick();
    if (capture) {
      if (std::optional<std::string> end = capture->TakeEnd()) {
        log.Warning(*end + " (" + std::to_string(capture->frames()) + " frames captured); no more images");
      }
    }
    if (notifier.watchdog_usec() > 0 && Clock::now() - last_ping >= ping_every) {
      notifier.Notify("WATCHDOG=1\nSTATUS=" + daemon.Summary());
      last_ping = Clock::now();
    }
  }
  notifier.Notify("STOPPING=1");
  if (g_stop_signal != 0) log.Info("signal " + std::to_string(g_stop_signal) + ": saving and stopping");
  daemon.Stop();
  if (replay) replay->CloseRecord();
  log.Info("stopped: " + daemon.Summary());
  return kExitOk;
}

}  // namespace

int RunHandeyed(int argc, char** argv) {
  CLI::App app{"handeyed: on-line hand-eye calibration daemon on LCM"};
  app.set_version_flag("--version", std::string("handeyed ") + HANDEYE_VERSION);
  Arguments args;
  app.add_option("--config", args.config,
                 "configuration (config/handeyed.yaml, or a scenario of handeye synth)")
      ->required();
  app.add_option("--lcm-url", args.lcm_url, "LCM URL (default " + std::string(io::kDefaultLcmUrl) + ")");
  app.add_option("--state-dir", args.state_dir, "state directory (default: daemon.state_dir)");
  app.add_option("--replay", args.replay,
                 "replay this LCM log on its own clock, as fast as possible, then exit");
  app.add_option("--record", args.record, "with --replay: write everything published to this log");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitBadInput;
  }
  try {
    return Run(args);
  } catch (const Error& e) {
    std::cerr << "handeyed: " << e.what() << "\n";
    // What the command line or the files it names can fix: exit 2, as handeye's (an I/O error
    // here is a log to replay or a state directory that cannot be opened at start).
    const bool bad_input = e.kind() == ErrorKind::kBadInput || e.kind() == ErrorKind::kBadOption ||
                           e.kind() == ErrorKind::kKinematics || e.kind() == ErrorKind::kIo;
    return bad_input ? kExitBadInput : kExitInternal;
  } catch (const std::invalid_argument& e) {
    std::cerr << "handeyed: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "handeyed: internal error: " << e.what() << "\n";
    return kExitInternal;
  }
}

}  // namespace handeye::daemon
