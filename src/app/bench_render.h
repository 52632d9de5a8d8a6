#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/scene.h"

namespace handeye::app {

/// `handeye-bench --render`: single-threaded timing of vision::Renderer on a typical scene
/// (a 9 x 6 chessboard, four textured boxes and a textured wall) seen by a 640 x 480 camera
/// with lens distortion, from a pose that changes every frame.
struct RenderBenchOptions {
  int frames = 300;        ///< timed frames
  int warmup_frames = 10;  ///< untimed frames first (caches, page faults)
  uint64_t seed = 1;       ///< textures, noise and the camera path
  int supersampling = 3;   ///< vision::RenderOptions::supersampling
  /// Throws std::invalid_argument naming the field.
  void Validate() const;
};

/// Per-frame render times, milliseconds.
struct RenderBenchResult {
  int frames = 0;
  int width = 0, height = 0, supersampling = 0, quads = 0;
  double setup_ms = 0.0;  ///< Renderer construction (ray precomputation), once per camera
  double median_ms = 0.0, p95_ms = 0.0, min_ms = 0.0, max_ms = 0.0;  ///< wall clock
  double mean_ms = 0.0;  ///< wall clock of all timed frames / frames
  double cpu_median_ms = 0.0, cpu_p95_ms = 0.0, cpu_max_ms = 0.0;  ///< CPU time of the rendering thread
  double cpu_mean_ms = 0.0;  ///< CPU time of all timed frames / frames: the sustained cost
  int cpu_max_frame = 0;     ///< pose index k (BenchCameraPose(board, k)) of the frame of cpu_max_ms
  std::string load_average = "unknown";  ///< /proc/loadavg before the run
  double mean_coverage = 0.0;  ///< fraction of pixels that are not background, mean over frames
};

RenderBenchResult RunRenderBench(const RenderBenchOptions& options);

/// The benchmark's typical scene (a 9 x 6 chessboard, four textured boxes, a textured wall, in
/// the board frame), its camera (640 x 480, lens distortion) and its camera path: frame k is
/// 0.6 m from the board centre, swinging up to 25 degrees (about 1 degree a frame at most).
/// Shared with `--tracking`.
vision::Scene BenchScene(uint64_t seed, const vision::ChessboardTarget& board);
vision::CameraModel BenchCamera();
Eigen::Isometry3d BenchCameraPose(const vision::ChessboardTarget& board, int k);

/// A markdown report with the figures and what they were measured on.
std::string FormatRenderBench(const RenderBenchOptions& options, const RenderBenchResult& result);

}  // namespace handeye::app
