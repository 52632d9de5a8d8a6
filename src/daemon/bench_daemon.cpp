// handeyed-bench: the daemon's per-message cost, replay speed and memory over a long run.
//
// The recorded log (a `handeye synth` log: joint states and images) is read into memory once
// and played through daemon::Daemon lap after lap, every message's stamp shifted by the laps
// before it, so that an hour of robot time needs only one recorded routine. Each message is
// timed from its delivery to the return of the daemon's handler: for the image that closes a
// station this is detection, the estimate and publishing, the latency from receipt to the
// estimate on the bus. With --refinement worker (the live daemon's way) that estimate is the
// linear one and the refinement runs on the worker thread; with inline it is the refined one,
// and the figure is the refinement's own cost. With --track-target every image is decoded and
// its target tracked (pipeline::StationPolicy::track_target), so the image rows are the
// per-frame cost of tracking, decoding included. Resident memory is sampled every simulated
// minute. Targetless, the machine's speed is measured before and after the run with
// vision::OpenCvTrackingMs on the log's images, and the front end's figures are also printed
// scaled to the machine the targets were set on. With --images raw-grey every image is
// rewritten as raw grey before the run, so that the front end's figures leave out the JPEG
// decompression an MJPEG camera costs. Output: a table on stdout. Not installed;
// built with -DHANDEYE_BUILD_BENCHMARKS=ON.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>
#include <string>
#include <vector>

#include <sys/resource.h>
#include <stdlib.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include "daemon.h"
#include "daemon_log.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/lcm_bus.h"
#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/scenario_file.h"
#include "handeye/pipeline/station_taker.h"
#include "handeye/vision/corner_tracker.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/tracking_yardstick.h"

namespace handeye::daemon {
namespace {

using Clock = std::chrono::steady_clock;

struct Event {
  std::string channel;
  std::vector<uint8_t> data;
  int64_t utime = 0;
};

// The joint_state_t and image_t encodings start with the 8-byte fingerprint and then the
// big-endian int64 utime: shifting a message in time rewrites those 8 bytes.
void ShiftStamp(std::vector<uint8_t>* data, int64_t utime) {
  if (data->size() < 16) return;  // not a message with a stamp: left as it is
  for (int k = 0; k < 8; ++k) (*data)[8 + k] = static_cast<uint8_t>(uint64_t(utime) >> (56 - 8 * k));
}

int64_t ReadStamp(const std::vector<uint8_t>& data) {
  uint64_t v = 0;
  for (int k = 0; k < 8; ++k) v = (v << 8) | data[8 + k];
  return static_cast<int64_t>(v);
}

// Durations in fixed log-spaced bins (0.01 us to 100 s, 200 bins a decade: percentiles within
// 1.2 %), so that the benchmark's own memory does not grow with the run.
class Histogram {
 public:
  void Add(double us) {
    ++count_;
    max_ = std::max(max_, us);
    const double decades = std::log10(std::max(us, kMinUs) / kMinUs);
    const size_t bin = std::min(bins_.size() - 1, static_cast<size_t>(decades * kPerDecade));
    ++bins_[bin];
  }
  // The upper edge of the bin holding the p-quantile, microseconds.
  double Quantile(double p) const {
    if (count_ == 0) return 0.0;
    const int64_t rank = static_cast<int64_t>(p * static_cast<double>(count_ - 1));
    int64_t seen = 0;
    for (size_t b = 0; b < bins_.size(); ++b) {
      seen += bins_[b];
      if (seen > rank) {
        return std::min(max_, kMinUs * std::pow(10.0, static_cast<double>(b + 1) / kPerDecade));
      }
    }
    return max_;
  }
  void Merge(const Histogram& other) {
    for (size_t b = 0; b < bins_.size(); ++b) bins_[b] += other.bins_[b];
    count_ += other.count_;
    max_ = std::max(max_, other.max_);
  }
  int64_t count() const { return count_; }
  double max() const { return max_; }

 private:
  static constexpr double kMinUs = 0.01;
  static constexpr double kPerDecade = 200.0;
  std::vector<int64_t> bins_ = std::vector<int64_t>(2000, 0);
  int64_t count_ = 0;
  double max_ = 0.0;
};

// Plays `events` `laps` times, shifted by a lap length each time; times each delivery. With
// speed > 0 each event waits for its time on the wall clock (speed 1: real time), so that
// the worker threads run between messages as they do live; 0: as fast as possible.
class LoopBus final : public io::Bus {
 public:
  LoopBus(const std::vector<Event>& events, int laps, int64_t lap_us, double speed)
      : events_(events), laps_(laps), lap_us_(lap_us), speed_(speed) {}

  void Publish(const std::string& channel, const uint8_t*, size_t size, int64_t) override {
    ++published_;
    published_bytes_ += static_cast<int64_t>(size);
    if (channel.find("ESTIMATE") != std::string::npos) ++estimates_;
  }
  void Subscribe(const std::string& channel_regex, Handler handler) override {
    subscriptions_.push_back({channel_regex, std::move(handler)});
  }
  int HandleOne(int) override {
    if (lap_ >= laps_) return -1;
    const Event& e = events_[next_];
    const int64_t shift = static_cast<int64_t>(lap_) * lap_us_;
    buffer_.assign(e.data.begin(), e.data.end());
    if (lap_ > 0) ShiftStamp(&buffer_, ReadStamp(buffer_) + shift);
    now_ = e.utime + shift;
    if (speed_ > 0.0) {
      if (lap_ == 0 && next_ == 0) wall0_ = Clock::now();
      const double due_us = static_cast<double>(now_ - events_.front().utime) / speed_;
      std::this_thread::sleep_until(wall0_ + std::chrono::microseconds(static_cast<int64_t>(due_us)));
    }
    const int64_t estimates_before = estimates_;
    const int64_t judged_before = frames_judged ? frames_judged() : 0;
    const Clock::time_point start = Clock::now();
    const double cpu_start = 1e3 * vision::ThreadCpuMs();
    for (const auto& [regex, handler] : subscriptions_) {
      if (regex == e.channel) Dispatch(handler, io::BusMessage{e.channel, buffer_.data(), buffer_.size(), now_});
    }
    const double us = std::chrono::duration<double, std::micro>(Clock::now() - start).count();
    const double cpu_us = 1e3 * vision::ThreadCpuMs() - cpu_start;
    if (frames_judged) {
      // The frames the message let the taker judge (and so track): its time shared among them.
      const int64_t judged = frames_judged() - judged_before;
      for (int64_t k = 0; k < judged; ++k) {
        frame_us.Add(us / static_cast<double>(judged));
        frame_cpu_us.Add(cpu_us / static_cast<double>(judged));
      }
    }
    if (estimates_ > estimates_before) {
      station_us.Add(us);
    } else if (e.channel.find("JOINT") != std::string::npos) {
      joint_us.Add(us);
    } else {
      image_us.Add(us);
    }
    if (++next_ == events_.size()) {
      next_ = 0;
      ++lap_;
    }
    return 1;
  }
  int64_t NowUtime() const override { return now_; }

  Histogram joint_us, image_us, station_us;
  // Targetless: how many frames the taker has judged so far, and the time per judged frame.
  std::function<int64_t()> frames_judged;
  Histogram frame_us, frame_cpu_us;
  int64_t estimates() const { return estimates_; }

 private:
  const std::vector<Event>& events_;
  int laps_;
  int64_t lap_us_;
  double speed_;
  Clock::time_point wall0_;
  int lap_ = 0;
  size_t next_ = 0;
  int64_t now_ = 0;
  int64_t published_ = 0, published_bytes_ = 0, estimates_ = 0;
  std::vector<uint8_t> buffer_;
  std::vector<std::pair<std::string, Handler>> subscriptions_;
};

// User and system time of the process (every thread), seconds.
double CpuSeconds() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double ResidentMb() {
  std::ifstream statm("/proc/self/statm");
  long pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return static_cast<double>(pages_resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / 1e6;
}

void Row(const char* what, const Histogram& us) {
  std::printf("| %s | %lld | %.3f | %.3f | %.3f |\n", what, static_cast<long long>(us.count()),
              us.Quantile(0.5) / 1e3, us.Quantile(0.99) / 1e3, us.max() / 1e3);
}

// The per-frame cost of tracking on the log's images, `passes` times over, outside the
// daemon: the decode, then vision::CornerTracker::Track, or while not tracking the front
// end's full detection (and Start when it finds the target). Every image is tracked, moving
// or still, as the daemon does with track_target.
void BenchTracking(const io::Scenario& config, const std::vector<Event>& events, int passes) {
  const std::unique_ptr<pipeline::FrontEnd> front_end = pipeline::MakeTargetFrontEnd(config);
  vision::CornerTrackerOptions options;
  options.window_px = config.daemon.track_window_px;
  options.pyramid_levels = config.daemon.track_pyramid_levels;
  options.min_points_fraction = config.daemon.track_min_points_fraction;
  const std::unique_ptr<vision::CornerTracker> tracker = front_end->MakeTracker(options);
  Histogram decode_us, track_us, detect_us;
  int64_t lost = 0, undecodable = 0;
  auto us_since = [](Clock::time_point t) {
    return std::chrono::duration<double, std::micro>(Clock::now() - t).count();
  };
  for (int pass = 0; pass < passes; ++pass) {
    for (const Event& e : events) {
      if (e.channel != config.camera.channel) continue;
      const io::DecodeResult<vision::EncodedImage> image = io::DecodeImage(e.data.data(), e.data.size());
      if (!image.ok()) {
        ++undecodable;
        continue;
      }
      Clock::time_point start = Clock::now();
      vision::GrayImage gray;
      try {
        gray = vision::Decode(image.value);
      } catch (const std::exception&) {
        ++undecodable;
        continue;
      }
      decode_us.Add(us_since(start));
      start = Clock::now();
      if (tracker->tracking()) {
        if (!tracker->Track(gray).tracking) ++lost;
        track_us.Add(us_since(start));
      } else {
        const pipeline::FrontEndObservation obs = front_end->Observe(gray);
        if (obs.found) tracker->Start(gray, obs.object_points, obs.image_points);
        detect_us.Add(us_since(start));
      }
    }
  }
  std::printf("\ntracking alone, %d passes over the log's %dx%d images (%lld lost, %lld undecodable):\n",
              passes, config.camera.model.width, config.camera.model.height,
              static_cast<long long>(lost), static_cast<long long>(undecodable));
  std::printf("\n| step | count | median ms | p99 ms | max ms |\n|---|---|---|---|---|\n");
  Row("decode (the image's pixels to grey)", decode_us);
  Row("track (KLT, PnP)", track_us);
  Row("full detection while not tracking", detect_us);
}

constexpr int kYardstickFrames = 150;

// The vision::OpenCvTrackingMs yardstick on the log's first kYardstickFrames camera images.
double OpenCvDefaults(const io::Scenario& config, const std::vector<Event>& events) {
  std::vector<vision::GrayImage> images;
  for (const Event& e : events) {
    if (static_cast<int>(images.size()) == kYardstickFrames) break;
    if (e.channel != config.camera.channel) continue;
    const io::DecodeResult<vision::EncodedImage> image = io::DecodeImage(e.data.data(), e.data.size());
    if (!image.ok()) continue;
    try {
      images.push_back(vision::Decode(image.value));
    } catch (const std::exception&) {
      continue;  // a corrupt frame: not part of the yardstick
    }
  }
  return vision::OpenCvTrackingMs(images, pipeline::MakePointTrackerOptions(config));
}

// Rewrites every camera image of `events` as raw grey (a Mono8 camera's format: nothing to
// decompress), keeping its stamp. Returns the median size of the images before, kB. An image
// that cannot be decoded stays as it was, for the daemon to refuse.
double ToRawGrey(const io::Scenario& config, std::vector<Event>* events) {
  std::vector<double> kb;
  for (Event& e : *events) {
    if (e.channel != config.camera.channel) continue;
    const io::DecodeResult<vision::EncodedImage> image = io::DecodeImage(e.data.data(), e.data.size());
    if (!image.ok()) continue;
    kb.push_back(1e-3 * static_cast<double>(image.value.data.size()));
    try {
      e.data = io::EncodeImage(
          vision::Encode(vision::Decode(image.value), vision::PixelFormat::kGray, image.value.utime));
    } catch (const std::exception&) {
      continue;
    }
  }
  if (kb.empty()) return 0.0;
  std::nth_element(kb.begin(), kb.begin() + static_cast<ptrdiff_t>(kb.size() / 2), kb.end());
  return kb[kb.size() / 2];
}

int Run(const std::string& config_path, const std::string& log_path, double hours,
        const std::string& state_dir, bool track_target, RefinementMode mode, double speed,
        bool raw_grey) {
  io::Scenario config = io::ReadScenarioFile(config_path, io::ScenarioUse::kConfiguration);
  if (track_target) config.daemon.track_target = true;
  std::vector<Event> events;
  {
    io::LogReader reader(log_path);
    for (size_t i = 0; i < reader.size(); ++i) {
      Event e;
      e.channel = reader.Info(i).channel;
      e.utime = reader.Info(i).utime;
      reader.ReadData(i, &e.data);
      events.push_back(std::move(e));
    }
  }
  if (events.size() < 2) throw io::InputError({{log_path, 0, "needs at least two events"}});
  const double logged_kb = raw_grey ? ToRawGrey(config, &events) : 0.0;
  // A lap is the log's length plus the mean event spacing, so that laps do not overlap.
  const int64_t span = events.back().utime - events.front().utime;
  const int64_t lap_us = span + span / static_cast<int64_t>(events.size() - 1);
  const int laps = std::max(1, static_cast<int>(hours * 3600e6 / static_cast<double>(lap_us) + 0.5));

  io::CreateDirectories(state_dir);
  std::ostringstream log_text;
  Log log(&log_text, Log::Level::kWarning);
  LoopBus bus(events, laps, lap_us, speed);
  Daemon daemon(config, &bus, state_dir, &log, mode);
  if (daemon.targetless()) {
    bus.frames_judged = [&daemon] {
      const pipeline::StationTakerCounters& c = daemon.taker().counters();
      return c.frames_tracked + c.tracking_lost + c.frames_undecodable;
    };
  }
  const double rss_start = ResidentMb();
  // Targetless: the yardstick before and after the run, to bracket the machine's speed.
  const double yardstick_before_ms = daemon.targetless() ? OpenCvDefaults(config, events) : 0.0;
  daemon.Start();
  const double cpu_start = CpuSeconds();
  const Clock::time_point start = Clock::now();
  std::vector<std::pair<double, double>> rss;  // (simulated minutes, MB)
  rss.reserve(static_cast<size_t>(hours * 60.0) + 2);
  int64_t next_sample_us = 60'000'000;
  const int64_t t0 = events.front().utime;
  while (bus.HandleOne(0) >= 0) {
    daemon.Tick();
    if (bus.NowUtime() - t0 >= next_sample_us) {
      rss.emplace_back(static_cast<double>(next_sample_us) / 60e6, ResidentMb());
      next_sample_us += 60'000'000;
    }
  }
  daemon.Stop();
  const double wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  const double cpu_end = CpuSeconds();
  const double simulated_s = static_cast<double>(laps) * static_cast<double>(lap_us) * 1e-6;

  std::printf("handeyed-bench: %s, %d laps of %.1f s (%.2f h of robot time), %zu events per lap, "
              "refinement %s, %s\n",
              log_path.c_str(), laps, static_cast<double>(lap_us) * 1e-6, simulated_s / 3600.0,
              events.size(), mode == RefinementMode::kWorker ? "on the worker thread" : "inline",
              speed > 0.0 ? ("played at " + std::to_string(speed) + "x real time").c_str() : "as fast as possible");
  const double cpu_percent = 100.0 * (cpu_end - cpu_start) / wall_s;
  if (raw_grey) {
    std::printf("images: raw grey, rewritten from the log's (median %.0f kB) before the run: the front end "
                "without decompression, as from a Mono8 camera\n",
                logged_kb);
  } else {
    std::printf("images: as logged\n");
  }
  std::printf("CPU: %.1f %% of one core over the run (every thread, the log's replay included)\n", cpu_percent);
  if (config.daemon.track_target) {
    const pipeline::StationTakerCounters& t = daemon.taker().counters();
    std::printf("tracking on: %lld of %lld images tracked, %lld lost, %lld with the target moving, "
                "%lld full detections\n",
                static_cast<long long>(t.frames_tracked), static_cast<long long>(t.frames),
                static_cast<long long>(t.tracking_lost), static_cast<long long>(t.target_moving),
                static_cast<long long>(t.detections));
  }
  std::printf("replay: %.1f s wall for %.0f s of log: %.1fx real time; %lld estimates published\n",
              wall_s, simulated_s, simulated_s / wall_s, static_cast<long long>(bus.estimates()));
  std::printf("\n| message (delivery to handler return) | count | median ms | p99 ms | max ms |\n");
  std::printf("|---|---|---|---|---|\n");
  Row("joint state", bus.joint_us);
  Row("image (no station)", bus.image_us);
  Row("image that closes a station (to estimate published)", bus.station_us);
  Histogram frames = bus.image_us;
  frames.Merge(bus.station_us);
  Row("every image", frames);
  if (daemon.targetless()) {
    const pipeline::StationTakerCounters& t = daemon.taker().counters();
    Row("targetless: a frame decoded, its points tracked, its keyframe handed on (inside the message that judged it)",
        bus.frame_us);
    Row("targetless: the same, CPU time of the thread that handled it (the rest of its wall time it waited for a core)",
        bus.frame_cpu_us);
    std::printf("targetless: %lld keyframes (%lld with the arm still), %lld frames tracked, %lld lost, "
                "%lld tracks detected\n",
                static_cast<long long>(t.keyframes), static_cast<long long>(t.stations),
                static_cast<long long>(t.frames_tracked), static_cast<long long>(t.tracking_lost),
                static_cast<long long>(t.tracks_detected));
    const double yardstick_after_ms = OpenCvDefaults(config, events);
    const double yardstick_ms = 0.5 * (yardstick_before_ms + yardstick_after_ms);
    std::printf("\nyardstick: OpenCV's calcOpticalFlowPyrLK at its defaults on the point tracker's corners in "
                "the log's first %d images, one thread, back to back, median: %.2f ms before the run and %.2f ms "
                "after. The reference figures' machine took %.1f ms.\n",
                kYardstickFrames, yardstick_before_ms, yardstick_after_ms, vision::kReferenceOpenCvTrackingMs);
    if (speed == 1.0) {  // the targets are for real time
      const double to_reference = vision::kReferenceOpenCvTrackingMs / yardstick_ms;
      std::printf("at that machine's speed (this run's figures times %.1f / %.2f): the front end's thread CPU "
                  "median %.2f ms (target <= 3), p99 %.2f ms (<= 10); CPU %.1f %% of one core (<= 25)\n",
                  vision::kReferenceOpenCvTrackingMs, yardstick_ms, to_reference * bus.frame_cpu_us.Quantile(0.5) / 1e3,
                  to_reference * bus.frame_cpu_us.Quantile(0.99) / 1e3, to_reference * cpu_percent);
    }
  }
  std::printf("\nresident memory: %.1f MB before start (the log in memory included)", rss_start);
  if (!rss.empty()) {
    std::printf(", %.1f MB after 1 min, %.1f MB at the end (%.0f min): growth %.2f MB after the first minute\n",
                rss.front().second, rss.back().second, rss.back().first, rss.back().second - rss.front().second);
    const size_t stride = std::max<size_t>(1, rss.size() / 6);
    std::printf("  samples (min: MB):");
    for (size_t i = 0; i < rss.size(); i += stride) std::printf(" %.0f: %.1f", rss[i].first, rss[i].second);
    std::printf("\n");
  } else {
    std::printf("\n");
  }
  std::printf("final: %s\n", daemon.Summary().c_str());
  if (config.daemon.track_target) BenchTracking(config, events, 3);
  return 0;
}

}  // namespace
}  // namespace handeye::daemon

int main(int argc, char** argv) {
  CLI::App app{"handeyed-bench: the daemon's per-message cost, replay speed and memory"};
  std::string config, log, state_dir;
  double hours = 1.0;
  bool track_target = false;
  app.add_option("--config", config, "daemon configuration (a scenario file)")->required()->check(CLI::ExistingFile);
  app.add_option("--log", log, "recorded log to play lap after lap")->required()->check(CLI::ExistingFile);
  app.add_option("--hours", hours, "robot time to simulate")->capture_default_str()->check(CLI::Range(1e-4, 100.0));
  app.add_option("--state-dir", state_dir,
                 "state directory, resumed from if it holds a state (default: a fresh temporary one, "
                 "removed at the end, so that every run starts from no stations)");
  app.add_flag("--track-target", track_target,
               "track the target in every image (daemon.track_target), whatever the configuration says");
  std::string images = "as-logged";
  app.add_option("--images", images,
                 "as-logged: the log's images as they are (the shipped logs: MJPEG); raw-grey: "
                 "every image rewritten as raw grey before the run, the front end's cost without "
                 "decompression (a Mono8 camera)")
      ->capture_default_str()
      ->check(CLI::IsMember({"as-logged", "raw-grey"}));
  double speed = 0.0;
  app.add_option("--speed", speed,
                 "play at this multiple of real time (1: as live, the worker threads between "
                 "messages); 0: as fast as possible")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1000.0));
  std::string refinement = "worker";
  app.add_option("--refinement", refinement,
                 "worker: the linear estimate at once, the refined one from the worker thread "
                 "(as handeyed runs live); inline: the refined estimate in the handler (as a replay)")
      ->capture_default_str()
      ->check(CLI::IsMember({"worker", "inline"}));
  CLI11_PARSE(app, argc, argv);
  std::string fresh;  // the default state directory, removed at the end
  if (state_dir.empty()) {
    std::string pattern = (std::filesystem::temp_directory_path() / "handeyed-bench.XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) {
      std::cerr << "handeyed-bench: cannot create a temporary state directory from " << pattern << "\n";
      return 2;
    }
    state_dir = fresh = pattern;
  }
  struct RemoveFresh {
    const std::string& dir;
    ~RemoveFresh() {
      std::error_code ec;
      if (!dir.empty()) std::filesystem::remove_all(dir, ec);
    }
  } remove_fresh{fresh};
  try {
    return handeye::daemon::Run(config, log, hours, state_dir, track_target,
                                refinement == "worker" ? handeye::daemon::RefinementMode::kWorker
                                                       : handeye::daemon::RefinementMode::kInline,
                                speed, images == "raw-grey");
  } catch (const std::exception& e) {
    std::cerr << "handeyed-bench: " << e.what() << "\n";
    return 2;
  }
}
