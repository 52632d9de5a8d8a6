#include "bench_render.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "handeye/core/synthetic.h"
#include "handeye/vision/renderer.h"
#include "handeye/vision/scene.h"
#include "handeye/vision/tracking_yardstick.h"

namespace handeye::app {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

}  // namespace

// The scene of the benchmark's "typical" case: the chessboard in the middle, boxes around and
// in front of it at several depths, a textured wall behind, all in the board frame `ref`.
vision::Scene BenchScene(uint64_t seed, const vision::ChessboardTarget& board) {
  vision::Scene scene;
  scene.quads.push_back(
      board.Quad(std::make_shared<vision::Texture>(vision::MakeChessboardTexture(board, 32))));
  auto wall = std::make_shared<vision::Texture>(vision::MakeRandomTexture(512, 512, seed));
  vision::TexturedQuad back{Eigen::Isometry3d::Identity(), 2.4, 1.8, wall};
  back.T_ref_quad.translation() = Eigen::Vector3d(-1.08, -0.82, 0.4);
  scene.quads.push_back(back);
  const Eigen::Vector3d centres[] = {
      {-0.20, -0.10, 0.05}, {0.42, 0.05, 0.02}, {0.10, 0.30, -0.05}, {-0.15, 0.28, 0.1}};
  uint64_t state = seed + 1;
  for (int k = 0; k < 4; ++k) {
    Eigen::Isometry3d T_ref_box = Eigen::Isometry3d::Identity();
    T_ref_box.linear() = (Eigen::AngleAxisd(core::Uniform01(&state), Eigen::Vector3d::UnitX()) *
                          Eigen::AngleAxisd(core::Uniform01(&state), Eigen::Vector3d::UnitY()))
                             .toRotationMatrix();
    T_ref_box.translation() = centres[k];
    scene.AddBox(T_ref_box, Eigen::Vector3d(0.12, 0.10, 0.08),
                 std::make_shared<vision::Texture>(
                     vision::MakeRandomTexture(256, 256, seed + 10 + static_cast<uint64_t>(k))));
  }
  return scene;
}

vision::CameraModel BenchCamera() {
  vision::CameraModel camera;
  camera.fx = 610.0;
  camera.fy = 605.0;
  camera.cx = 322.3;
  camera.cy = 236.8;
  camera.distortion << -0.12, 0.05, 0.0008, -0.0005, 0.0;
  return camera;
}

Eigen::Isometry3d BenchCameraPose(const vision::ChessboardTarget& board, int k) {
  const Eigen::Vector3d centre_ref(0.5 * (board.inner_cols - 1) * board.square_m,
                                   0.5 * (board.inner_rows - 1) * board.square_m, 0.0);
  const double phase = 0.05 * k;
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.3 * std::sin(phase), Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(0.45 * std::sin(0.7 * phase), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.2 * std::sin(0.3 * phase), Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  Eigen::Isometry3d T_cam_ref = Eigen::Isometry3d::Identity();
  T_cam_ref.linear() = R;
  T_cam_ref.translation() = Eigen::Vector3d(0.0, 0.0, 0.6 + 0.1 * std::sin(phase)) - R * centre_ref;
  return T_cam_ref;
}

namespace {

double Percentile(std::vector<double> sorted, double fraction) {
  std::sort(sorted.begin(), sorted.end());
  const size_t index = static_cast<size_t>(std::ceil(fraction * static_cast<double>(sorted.size()))) - 1;
  return sorted[std::min(index, sorted.size() - 1)];
}

// "faster / NOT faster than real time at 30 fps" on the mean (throughput) and, separately, on
// the p95 (the frames a real-time consumer would drop).
std::string Verdict(double mean_ms, double p95_ms) {
  constexpr double kBudgetMs = 1000.0 / 30.0;
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(2);
  os << "mean " << mean_ms << " ms (" << 1000.0 / mean_ms << " fps) "
     << (mean_ms < kBudgetMs ? "under" : "OVER") << " 33.33 ms, so the throughput is "
     << (mean_ms < kBudgetMs ? "" : "NOT ") << "faster than real time at 30 fps; p95 " << p95_ms
     << " ms " << (p95_ms < kBudgetMs ? "under" : "OVER") << " 33.33 ms, so "
     << (p95_ms < kBudgetMs ? "" : "NOT ") << "95 % of the frames are faster than real time";
  return os.str();
}

}  // namespace

void RenderBenchOptions::Validate() const {
  if (frames < 1) throw std::invalid_argument("--frames " + std::to_string(frames) + " < 1");
  if (warmup_frames < 0) {
    throw std::invalid_argument("warmup_frames " + std::to_string(warmup_frames) + " < 0");
  }
  vision::RenderOptions render;
  render.supersampling = supersampling;
  render.Validate();
}

RenderBenchResult RunRenderBench(const RenderBenchOptions& options) {
  options.Validate();
  const vision::CameraModel camera = BenchCamera();
  vision::RenderOptions render;
  render.supersampling = options.supersampling;
  const vision::ChessboardTarget board;
  const vision::Scene scene = BenchScene(options.seed, board);

  RenderBenchResult result;
  {
    std::ifstream in("/proc/loadavg");
    std::string one, five, fifteen;
    if (in >> one >> five >> fifteen) result.load_average = one + ", " + five + ", " + fifteen;
  }
  const auto setup_start = Clock::now();
  const vision::Renderer renderer(camera, render);
  result.setup_ms = MsSince(setup_start);
  result.width = camera.width;
  result.height = camera.height;
  result.supersampling = render.supersampling;
  result.quads = static_cast<int>(scene.quads.size());

  std::vector<double> times, cpu_times;
  double cpu_total_ms = 0.0, total_ms = 0.0;
  double coverage = 0.0;
  for (int k = 0; k < options.warmup_frames + options.frames; ++k) {
    const Eigen::Isometry3d T_cam_ref = BenchCameraPose(board, k);
    const auto start = Clock::now();
    const double cpu_start = vision::ThreadCpuMs();
    const vision::GrayImage image = renderer.Render(scene, T_cam_ref, options.seed + k);
    const double cpu_ms = vision::ThreadCpuMs() - cpu_start;
    const double ms = MsSince(start);
    if (k < options.warmup_frames) continue;
    times.push_back(ms);
    cpu_times.push_back(cpu_ms);
    total_ms += ms;
    cpu_total_ms += cpu_ms;
    if (cpu_ms > result.cpu_max_ms) {
      result.cpu_max_ms = cpu_ms;
      result.cpu_max_frame = k;
    }
    // Coverage from a noise-free twin would double the work; count pixels far from the
    // background grey instead (noise sigma 2 rarely moves a pixel by 6).
    int covered = 0;
    for (const uint8_t v : image.pixels) covered += std::abs(int(v) - int(scene.background)) > 6;
    coverage += static_cast<double>(covered) / static_cast<double>(image.pixels.size());
  }
  result.frames = options.frames;
  result.median_ms = Percentile(times, 0.5);
  result.p95_ms = Percentile(times, 0.95);
  result.min_ms = *std::min_element(times.begin(), times.end());
  result.max_ms = *std::max_element(times.begin(), times.end());
  result.cpu_median_ms = Percentile(cpu_times, 0.5);
  result.cpu_p95_ms = Percentile(cpu_times, 0.95);
  result.mean_ms = total_ms / options.frames;
  result.cpu_mean_ms = cpu_total_ms / options.frames;
  result.mean_coverage = coverage / options.frames;
  return result;
}

std::string FormatRenderBench(const RenderBenchOptions& options, const RenderBenchResult& r) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(2);
  os << "# handeye-bench --render\n\n"
     << "vision::Renderer, one thread, " << r.width << " x " << r.height << ", supersampling "
     << r.supersampling << " x " << r.supersampling << " (" << r.width * r.height * r.supersampling * r.supersampling
     << " rays per frame), noise sigma 2, lens distortion; scene: 9 x 6 chessboard, 4 textured "
        "boxes, textured wall ("
     << r.quads << " quads), a new camera pose every frame; about " << 100.0 * r.mean_coverage
     << " % of the pixels non-background. " << r.frames << " timed frames after "
     << options.warmup_frames << " warm-up frames, seed " << options.seed << ".\n\n"
     << "| figure | ms |\n|---|---|\n"
     << "| mean per frame (all timed frames / frames), wall clock | " << r.mean_ms << " |\n"
     << "| median per frame, wall clock | " << r.median_ms << " |\n"
     << "| p95 per frame, wall clock | " << r.p95_ms << " |\n"
     << "| min / max per frame, wall clock | " << r.min_ms << " / " << r.max_ms << " |\n"
     << "| mean per frame (all timed frames / frames), thread CPU time | " << r.cpu_mean_ms << " |\n"
     << "| median per frame, thread CPU time | " << r.cpu_median_ms << " |\n"
     << "| p95 per frame, thread CPU time | " << r.cpu_p95_ms << " |\n"
     << "| max per frame, thread CPU time (pose k = " << r.cpu_max_frame << ") | " << r.cpu_max_ms << " |\n"
     << "| real-time budget at 30 fps | 33.33 |\n"
     << "| Renderer construction (once per camera) | " << r.setup_ms << " |\n\n"
     << "Throughput: " << 1000.0 / r.mean_ms << " frames per second wall clock, "
     << 1000.0 / r.cpu_mean_ms << " frames per second of one core's CPU time.\n\n"
     << "Load average before the run: " << r.load_average << ".\n\n"
     << "Wall clock: " << Verdict(r.mean_ms, r.p95_ms) << ".\nOne core's CPU time: "
     << Verdict(r.cpu_mean_ms, r.cpu_p95_ms) << ".\n";
  return os.str();
}

}  // namespace handeye::app
