#include "handeye/robot/time_offset.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"

namespace handeye::robot {
namespace {

using Catch::Matchers::Contains;
using Catch::Matchers::WithinAbs;
using Status = TimeOffsetEstimate::Status;

// The recovery target: well above the estimator's spread (a few tenths of a millisecond with
// protocol noise, see the honesty test) and well below a camera period.
constexpr double kOffsetTolS = 0.002;
// The standard deviation is honest when the RMS of (estimate - truth) / std lies within a
// factor of 2 of one; over 40 draws the RMS itself scatters by about 11 %.
constexpr double kHonestyFactor = 2.0;

// A smooth continuous arm motion: each rotation-vector and translation component a sum of
// three sinusoids (0.04 to 0.2 Hz), angular speeds up to about 1 rad/s like a robot's.
struct Trajectory {
  Eigen::Matrix3d R_start = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_start = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, 3> rot_amplitude, rot_frequency, rot_phase;
  Eigen::Matrix<double, 3, 3> trans_amplitude, trans_frequency, trans_phase;
  double speed = 1.0;  // scales the rotation amplitudes
  bool translate = true;

  Eigen::Isometry3d At(double t_s) const {
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    Eigen::Vector3d p = p_start;
    for (int axis = 0; axis < 3; ++axis) {
      for (int k = 0; k < 3; ++k) {
        w(axis) += speed * rot_amplitude(axis, k) *
                   std::sin(2.0 * M_PI * rot_frequency(axis, k) * t_s + rot_phase(axis, k));
        if (translate) {
          p(axis) += trans_amplitude(axis, k) *
                     std::sin(2.0 * M_PI * trans_frequency(axis, k) * t_s + trans_phase(axis, k));
        }
      }
    }
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R_start * core::ExpSO3(w);
    T.translation() = p;
    return T;
  }
};

double UniformIn(uint64_t* state, double lo, double hi) {
  return lo + (hi - lo) * core::Uniform01(state);
}

Trajectory RandomTrajectory(uint64_t* state) {
  Trajectory m;
  m.R_start = core::ExpSO3(Eigen::Vector3d(UniformIn(state, -1, 1), UniformIn(state, -1, 1),
                                           UniformIn(state, -1, 1)));
  m.p_start = Eigen::Vector3d(UniformIn(state, 0.3, 0.6), UniformIn(state, -0.3, 0.3),
                              UniformIn(state, 0.3, 0.6));
  for (int axis = 0; axis < 3; ++axis) {
    for (int k = 0; k < 3; ++k) {
      m.rot_amplitude(axis, k) = UniformIn(state, 0.15, 0.35);
      m.rot_frequency(axis, k) = UniformIn(state, 0.04, 0.2);
      m.rot_phase(axis, k) = UniformIn(state, 0.0, 2.0 * M_PI);
      m.trans_amplitude(axis, k) = UniformIn(state, 0.03, 0.1);
      m.trans_frequency(axis, k) = UniformIn(state, 0.04, 0.2);
      m.trans_phase(axis, k) = UniformIn(state, 0.0, 2.0 * M_PI);
    }
  }
  return m;
}

// Noise as the protocol adds it: to the rotation vector and to the translation.
Eigen::Isometry3d AddNoise(const Eigen::Isometry3d& T, uint64_t* state, double rot_sigma,
                           double trans_sigma) {
  Eigen::Vector3d w = core::LogSO3(T.linear());
  Eigen::Vector3d t = T.translation();
  for (int k = 0; k < 3; ++k) {
    w(k) += rot_sigma * core::StandardNormal(state);
    t(k) += trans_sigma * core::StandardNormal(state);
  }
  return core::MakeIsometry(w, t);
}

struct StreamSpec {
  core::Setup setup = core::Setup::kEyeInHand;
  double duration_s = 60.0;
  double offset_s = 0.0;  // camera stamp + offset = robot stamp
  double speed = 1.0;
  bool translate = true;
  bool rotate = true;
};

struct Stream {
  std::vector<RobotSample> robot;
  std::vector<CameraSample> camera;
};

// Hand poses at 50 Hz on the robot clock, camera poses at 30 Hz on the camera clock from
// H X C = Z at the true instant, both with the protocol's noise levels.
Stream MakeStream(const StreamSpec& spec, uint64_t seed) {
  const core::ProtocolOptions protocol;
  uint64_t state = seed * 7919 + 17;
  const Eigen::Isometry3d X = core::RandomProtocolPose(
      &state, protocol.x_min_angle_rad, protocol.x_max_angle_rad, protocol.x_min_trans_m,
      protocol.x_max_trans_m);
  const Eigen::Isometry3d Z = core::RandomProtocolPose(
      &state, protocol.target_min_angle_rad, protocol.target_max_angle_rad,
      protocol.target_min_trans_m, protocol.target_max_trans_m);
  Trajectory trajectory = RandomTrajectory(&state);
  trajectory.speed = spec.rotate ? spec.speed : 0.0;
  trajectory.translate = spec.translate;

  Stream stream;
  const auto seconds = [](int64_t utime) { return 1e-6 * static_cast<double>(utime); };
  const int64_t duration_us = std::llround(spec.duration_s * 1e6);
  constexpr int64_t kRobotPeriodUs = 20'000;
  for (int64_t utime = 0; utime <= duration_us; utime += kRobotPeriodUs) {
    stream.robot.push_back({utime, AddNoise(trajectory.At(seconds(utime)), &state,
                                            protocol.robot_rot_noise_rad,
                                            protocol.robot_trans_noise_m)});
  }
  const int64_t offset_us = std::llround(spec.offset_s * 1e6);
  constexpr int kCameraRateHz = 30;
  for (int k = 0;; ++k) {
    // Camera clock: k / 30 s, rounded to the microsecond.
    const int64_t camera_utime = (2'000'000LL * k + kCameraRateHz) / (2 * kCameraRateHz);
    if (camera_utime > duration_us) break;
    const Eigen::Isometry3d T_base_ee = trajectory.At(seconds(camera_utime + offset_us));
    const Eigen::Isometry3d T_cam_ref =
        X.inverse() * core::HandPose(spec.setup, T_base_ee).inverse() * Z;
    stream.camera.push_back({camera_utime, AddNoise(T_cam_ref, &state,
                                                    protocol.camera_rot_noise_rad,
                                                    protocol.camera_trans_noise_m)});
  }
  return stream;
}

TimeOffsetEstimate Estimate(const Stream& stream, core::Setup setup,
                            const TimeOffsetOptions& options = {}) {
  options.Validate();
  return EstimateTimeOffset(stream.robot, stream.camera, setup, options);
}

TEST_CASE("EstimateTimeOffset recovers known offsets from 50 Hz hand and 30 Hz camera streams",
          "[time_offset]") {
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  const double offset_s = GENERATE(-0.005, 0.005, 0.02, 0.05, -0.05);
  const int seed = GENERATE(range(0, 3));
  StreamSpec spec;
  spec.setup = setup;
  spec.offset_s = offset_s;
  const Stream stream = MakeStream(spec, seed);
  CAPTURE(static_cast<int>(setup), offset_s, seed);
  const TimeOffsetEstimate estimate = Estimate(stream, setup);
  INFO(estimate.message);
  REQUIRE(estimate.status == Status::kOk);
  CHECK_THAT(estimate.seconds, WithinAbs(offset_s, kOffsetTolS));
  CHECK(estimate.std_seconds > 0.0);
  CHECK(estimate.std_seconds < kOffsetTolS);
  CHECK(estimate.offset_us() == std::llround(estimate.seconds * 1e6));
  // Thousands of samples, bounded work.
  CHECK(stream.robot.size() > 2500);
  CHECK(stream.camera.size() > 1500);
  CHECK(estimate.stations <= TimeOffsetOptions{}.max_stations);
  CHECK(estimate.pairs <= TimeOffsetOptions{}.max_pairs);
  CHECK(estimate.pairs >= TimeOffsetOptions{}.min_pairs);
}

TEST_CASE("EstimateTimeOffset's standard deviation matches its spread over seeds",
          "[time_offset]") {
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  constexpr double kOffsetS = 0.02;
  constexpr int kSeeds = 20;
  double sum_z2 = 0.0;
  for (int seed = 100; seed < 100 + kSeeds; ++seed) {
    StreamSpec spec;
    spec.setup = setup;
    spec.offset_s = kOffsetS;
    const TimeOffsetEstimate estimate = Estimate(MakeStream(spec, seed), setup);
    INFO(estimate.message);
    REQUIRE(estimate.status == Status::kOk);
    const double z = (estimate.seconds - kOffsetS) / estimate.std_seconds;
    sum_z2 += z * z;
  }
  const double rms_z = std::sqrt(sum_z2 / kSeeds);
  CAPTURE(static_cast<int>(setup));
  CHECK(rms_z >= 1.0 / kHonestyFactor);
  CHECK(rms_z <= kHonestyFactor);
}

TEST_CASE("EstimateTimeOffset is deterministic and ignores the order of camera samples",
          "[time_offset]") {
  StreamSpec spec;
  spec.offset_s = 0.013;
  Stream stream = MakeStream(spec, 7);
  const TimeOffsetEstimate first = Estimate(stream, spec.setup);
  const TimeOffsetEstimate again = Estimate(stream, spec.setup);
  std::reverse(stream.camera.begin(), stream.camera.end());
  const TimeOffsetEstimate reversed = Estimate(stream, spec.setup);
  REQUIRE(first.status == Status::kOk);
  CHECK(again.seconds == first.seconds);
  CHECK(again.std_seconds == first.std_seconds);
  CHECK(reversed.seconds == first.seconds);
  CHECK(reversed.std_seconds == first.std_seconds);
}

TEST_CASE("EstimateTimeOffset refuses a stationary robot", "[time_offset]") {
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  StreamSpec spec;
  spec.setup = setup;
  spec.rotate = false;
  spec.translate = false;
  const TimeOffsetEstimate estimate = Estimate(MakeStream(spec, 3), setup);
  CHECK(estimate.status == Status::kNoRotation);
  CHECK_FALSE(estimate.usable());
  CHECK_THAT(estimate.message, Contains("no rotation"));
  CHECK(estimate.std_seconds == 0.0);
}

TEST_CASE("EstimateTimeOffset refuses a robot that only translates", "[time_offset]") {
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  StreamSpec spec;
  spec.setup = setup;
  spec.rotate = false;
  spec.offset_s = 0.02;
  const TimeOffsetEstimate estimate = Estimate(MakeStream(spec, 4), setup);
  CHECK(estimate.status == Status::kNoRotation);
  CHECK_THAT(estimate.message, Contains("translating"));
}

TEST_CASE("EstimateTimeOffset refuses a minimum at the edge of the range", "[time_offset]") {
  StreamSpec spec;
  spec.offset_s = 0.3;
  const Stream stream = MakeStream(spec, 5);
  TimeOffsetOptions options;
  options.half_range_s = 0.2;
  const TimeOffsetEstimate estimate = Estimate(stream, spec.setup, options);
  CHECK(estimate.status == Status::kAtRangeEdge);
  CHECK_THAT(estimate.message, Contains("edge of the range"));
  CHECK_THAT(estimate.seconds, WithinAbs(0.2, 1e-9));

  // The same stream with the range moved over the offset.
  options.center_s = 0.25;
  const TimeOffsetEstimate moved = Estimate(stream, spec.setup, options);
  INFO(moved.message);
  REQUIRE(moved.status == Status::kOk);
  CHECK_THAT(moved.seconds, WithinAbs(spec.offset_s, kOffsetTolS));
}

TEST_CASE("EstimateTimeOffset refuses a flat cost (an arm turning too slowly)",
          "[time_offset]") {
  StreamSpec spec;
  spec.offset_s = 0.02;
  spec.duration_s = 90.0;
  // Peak angular speeds of a few mrad/s: the arm still turns by more than min_pair_angle_rad
  // over the recording, but half a second of offset moves it by less than the noise.
  spec.speed = 0.004;
  spec.translate = false;
  TimeOffsetOptions options;
  options.min_pair_angle_rad = 0.002;
  const TimeOffsetEstimate estimate = Estimate(MakeStream(spec, 6), spec.setup, options);
  CHECK(estimate.status == Status::kFlatCost);
  CHECK_THAT(estimate.message, Contains("flat cost"));
}

TEST_CASE("EstimateTimeOffset refuses too few samples", "[time_offset]") {
  SECTION("a recording shorter than the range") {
    StreamSpec spec;
    spec.duration_s = 0.8;
    const TimeOffsetEstimate estimate = Estimate(MakeStream(spec, 8), spec.setup);
    CHECK(estimate.status == Status::kTooFewSamples);
    CHECK_THAT(estimate.message, Contains("too few samples"));
  }
  SECTION("no camera samples") {
    Stream stream = MakeStream(StreamSpec{}, 9);
    stream.camera.clear();
    CHECK(Estimate(stream, core::Setup::kEyeInHand).status == Status::kTooFewSamples);
  }
  SECTION("no robot samples") {
    Stream stream = MakeStream(StreamSpec{}, 10);
    stream.robot.clear();
    CHECK(Estimate(stream, core::Setup::kEyeInHand).status == Status::kTooFewSamples);
  }
}

TEST_CASE("TimeOffsetOptions::Validate names the offending field", "[time_offset]") {
  const auto refused = [](auto change, const std::string& field) {
    TimeOffsetOptions options;
    change(options);
    CAPTURE(field);
    CHECK_THROWS_WITH(options.Validate(), Contains("TimeOffsetOptions." + field));
  };
  CHECK_NOTHROW(TimeOffsetOptions{}.Validate());
  refused([](TimeOffsetOptions& o) { o.center_s = NAN; }, "center_s");
  refused([](TimeOffsetOptions& o) { o.half_range_s = 0.0; }, "half_range_s");
  refused([](TimeOffsetOptions& o) { o.half_range_s = INFINITY; }, "half_range_s");
  refused([](TimeOffsetOptions& o) { o.grid_step_s = -0.01; }, "grid_step_s");
  refused([](TimeOffsetOptions& o) { o.grid_step_s = 1.0; }, "grid_step_s");
  refused([](TimeOffsetOptions& o) { o.tolerance_s = 1e-7; }, "tolerance_s");
  refused([](TimeOffsetOptions& o) { o.curvature_step_s = 0.0; }, "curvature_step_s");
  refused([](TimeOffsetOptions& o) { o.min_stations = 1; }, "min_stations");
  refused([](TimeOffsetOptions& o) { o.max_stations = 10; }, "max_stations");
  refused([](TimeOffsetOptions& o) { o.min_pairs = 0; }, "min_pairs");
  refused([](TimeOffsetOptions& o) { o.max_pairs = 10; }, "max_pairs");
  refused([](TimeOffsetOptions& o) { o.min_pair_angle_rad = 0.0; }, "min_pair_angle_rad");
  refused([](TimeOffsetOptions& o) { o.min_pair_angle_rad = 4.0; }, "min_pair_angle_rad");
  refused([](TimeOffsetOptions& o) { o.min_cost_rise = 0.0; }, "min_cost_rise");
  refused([](TimeOffsetOptions& o) { o.smoothing_shifts = 0; }, "smoothing_shifts");
  refused([](TimeOffsetOptions& o) { o.max_dt_us = -1; }, "max_dt_us");
}

TEST_CASE("ToString names every time offset status", "[time_offset]") {
  CHECK(std::string(ToString(Status::kOk)) == "ok");
  CHECK(std::string(ToString(Status::kTooFewSamples)) == "too_few_samples");
  CHECK(std::string(ToString(Status::kNoRotation)) == "no_rotation");
  CHECK(std::string(ToString(Status::kFlatCost)) == "flat_cost");
  CHECK(std::string(ToString(Status::kAtRangeEdge)) == "at_range_edge");
}

}  // namespace
}  // namespace handeye::robot
