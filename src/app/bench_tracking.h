#pragma once

#include <cstdint>
#include <string>

namespace handeye::app {

/// `handeye-bench --tracking`: the targetless mode's point tracking on the benchmark's rendered
/// frames (bench_render.h: 640 x 480, lens distortion, a camera swinging up to about 1 degree
/// a frame), single-threaded, against OpenCV's pyramidal Lucas-Kanade at its defaults on the
/// same frames, with the true endpoint of every carried track (the tracked pixel's ray cast into
/// the scene in one frame and projected into the next).
struct TrackingBenchOptions {
  int frames = 300;  ///< rendered and tracked frames
  uint64_t seed = 1;
  /// Milliseconds the thread sleeps before each timed call (a live camera's frame period: 33
  /// at 30 fps), so that each starts on an idle core, as it does live; 0: back to back.
  int pace_ms = 0;
  /// Every this many frames one is dropped (neither tracker sees it; the stamps show the gap),
  /// as a camera drops frames; 0: none.
  int drop_every = 0;
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// Runs the benchmark and returns its markdown report.
std::string RunTrackingBench(const TrackingBenchOptions& options);

}  // namespace handeye::app
