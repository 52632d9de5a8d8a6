#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "handeye/io/lcm_bus.h"
#include "handeye/vision/video_source.h"

namespace handeye::daemon {

/// A thread that reads frames from a vision::VideoSource (a V4L2 device, or a video file played
/// at its frame rate), stamps each on the bus clock when the read returns (the wall clock LCM
/// stamps received messages with; daemon.time_offset_s corrects the camera's latency), and
/// injects it as a raw grey image_t into `channel`'s queue of the bus
/// (io::QueuedLcmBus::Inject). The daemon takes it as any image received over LCM: the same
/// queue and drop-oldest rule, the same checks and counters. When the source ends (the end of
/// the file, a device that stops) the thread stops and TakeEnd says why once; the daemon's
/// input timeout then says in status_t that the camera stopped.
class FrameCapture {
 public:
  /// Starts the thread. `bus` outlives this object.
  FrameCapture(std::unique_ptr<vision::VideoSource> source, io::QueuedLcmBus* bus,
               std::string channel);
  /// Stops the thread after the frame it is reading (at most one frame period for a file; a
  /// device read returns within the driver's timeout).
  ~FrameCapture();
  FrameCapture(const FrameCapture&) = delete;
  FrameCapture& operator=(const FrameCapture&) = delete;

  /// Frames injected so far.
  int64_t frames() const { return frames_.load(); }
  /// Why the source ended, the first time it is asked after it did; nullopt otherwise.
  std::optional<std::string> TakeEnd();

 private:
  void Run();

  std::unique_ptr<vision::VideoSource> source_;
  io::QueuedLcmBus* bus_;
  std::string channel_;
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> frames_{0};
  std::mutex mutex_;
  std::string end_reason_;  // guarded by mutex_
  bool end_taken_ = false;  // guarded by mutex_
  std::thread thread_;
};

}  // namespace handeye::daemon
