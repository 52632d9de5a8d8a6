#pragma once

#include <vector>

#include "handeye/vision/image.h"
#include "handeye/vision/point_tracker.h"

namespace handeye::vision {

/// What OpenCV's calcOpticalFlowPyrLK at its defaults took per frame on the machine the
/// project's tracking targets were set on (640x480, 300 tracks, one core), milliseconds.
inline constexpr double kReferenceOpenCvTrackingMs = 3.1;

/// CPU time of the calling thread, milliseconds: what a step costs one core, whatever else the
/// machine runs at the same time (wall-clock figures include waiting for a core).
double ThreadCpuMs();

/// The yardstick the benchmarks measure a machine's speed with, so that their figures can be
/// read against targets set on another machine: OpenCV's calcOpticalFlowPyrLK at its defaults
/// (21x21 window, 3 levels, 30 iterations), forward only, from each of `frames` to the next,
/// on `corners`' features (goodFeaturesToTrack with its max_tracks, quality and
/// min_distance_px, topped up below min_tracks), on one thread, back to back. Returns the
/// median thread CPU time per frame, milliseconds. Throws std::invalid_argument when fewer
/// than two frames or no features are given.
double OpenCvTrackingMs(const std::vector<GrayImage>& frames, const PointTrackerOptions& corners);

}  // namespace handeye::vision
