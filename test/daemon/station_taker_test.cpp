#include "handeye/pipeline/station_taker.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/scenario_file.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/renderer.h"
#include "support/matchers.h"
#include "support/synth_log.h"
#include "vision/scene_fixtures.h"

namespace handeye::pipeline {
namespace {

// Feeds the synthetic log to a StationTaker built from its scenario.
struct Fed {
  std::vector<core::Station> stations;
  StationTakerCounters counters;
};

Fed Feed(const StationPolicy& policy, bool joints = true) {
  const test::SynthLog& synth = test::ShortChessboardLog();
  const io::Scenario config = io::ReadScenarioFile(synth.scenario, io::ScenarioUse::kConfiguration);
  StationTaker taker(io::BuildChain(config.robot),
                     std::make_unique<ChessboardFrontEnd>(config.scene.chessboards.front().target,
                                                          config.camera.model, 2.0),
                     policy);
  io::LogReader reader(synth.log);
  std::vector<uint8_t> data;
  Fed fed;
  for (size_t i = 0; i < reader.size(); ++i) {
    reader.ReadData(i, &data);
    if (reader.Info(i).channel == config.joint_states.channel && joints) {
      const auto js = io::DecodeJointState(data.data(), data.size());
      REQUIRE(js.ok());
      taker.AddJointState(js.value);
    } else if (reader.Info(i).channel == config.camera.channel) {
      const auto image = io::DecodeImage(data.data(), data.size());
      REQUIRE(image.ok());
      taker.AddImage(image.value);
    }
    taker.Process(&fed.stations);
  }
  fed.counters = taker.counters();
  return fed;
}

TEST_CASE("one station per still period, with the target found, the front end run only there",
          "[pipeline]") {
  const Fed fed = Feed(StationPolicy{});
  // Home and the 10 stations of the routine.
  CHECK(fed.stations.size() == 11);
  CHECK(fed.counters.stations == 11);
  CHECK(fed.counters.target_not_found == 0);
  CHECK(fed.counters.detections == 11);  // no detection on frames that cannot become stations
  CHECK(fed.counters.frames_dropped == 0);
  for (size_t i = 1; i < fed.stations.size(); ++i) CHECK(fed.stations[i].utime > fed.stations[i - 1].utime);
}

TEST_CASE("a still period too close to the previous station gives no station", "[pipeline]") {
  StationPolicy policy;
  policy.min_rotation_deg = 170.0;
  policy.min_translation_m = 10.0;
  const Fed fed = Feed(policy);
  CHECK(fed.stations.size() == 1);  // the first is always taken
  CHECK(fed.counters.too_close == 10);
}

TEST_CASE("frames waiting for joint states that never come are dropped oldest first and counted",
          "[pipeline]") {
  StationPolicy policy;
  policy.max_pending_frames = 8;
  const Fed fed = Feed(policy, /*joints=*/false);
  CHECK(fed.stations.empty());
  CHECK(fed.counters.frames_dropped == fed.counters.frames - 8);
}

TEST_CASE("a station policy with an invalid field is refused naming it", "[pipeline]") {
  StationPolicy p;
  p.still_window_us = 0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("still_window_us"));
  p = StationPolicy{};
  p.min_rotation_deg = -1.0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("min_rotation_deg"));
  p = StationPolicy{};
  p.target_still_px = 0.0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("target_still_px"));
  p = StationPolicy{};
  p.redetect_every_frames = 0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("redetect_every_frames"));
  p = StationPolicy{};
  p.tracker.window_px = 0;
  CHECK_THROWS_WITH(p.Validate(), Catch::Contains("tracker.window_px"));
}

TEST_CASE("with tracking, the log gives the same stations as without, the target tracked between",
          "[pipeline][tracking]") {
  const Fed plain = Feed(StationPolicy{});
  StationPolicy policy;
  policy.track_target = true;
  const Fed tracked = Feed(policy);
  REQUIRE(tracked.stations.size() == plain.stations.size());
  for (size_t i = 0; i < plain.stations.size(); ++i) {
    INFO("station " << i);
    // The same still pose, seen perhaps on a later frame of its still period.
    CHECK_THAT(tracked.stations[i].T_base_ee, test::IsometryNear(plain.stations[i].T_base_ee, 1e-4, 1e-4));
    CHECK_THAT(tracked.stations[i].T_cam_ref, test::IsometryNear(plain.stations[i].T_cam_ref, 2e-3, 1e-3));
  }
  CHECK(tracked.counters.target_not_found == 0);
  CHECK(tracked.counters.frames_tracked > tracked.counters.frames / 2);
  CHECK(tracked.counters.frames_undecodable == 0);
  // The moves lose the target now and then; a full detection on at most one frame in ten
  // while lost, plus one per station.
  CHECK(tracked.counters.detections <=
        tracked.counters.stations + tracked.counters.frames / policy.redetect_every_frames + 1);
}

// A still arm in front of a chessboard at 0.5 m whose pose in the camera is T_cam_ref(frame)
// (nullopt: a blank frame), fed frame by frame at 30 fps with joint states at 250 Hz.
class StillArm {
 public:
  static constexpr int64_t kFrameUs = 33'333;
  // Stamp of frame i; the joint states start half a second before frame 0.
  static int64_t FrameUtime(int i) { return 1'000'000 + i * kFrameUs; }

  explicit StillArm(const StationPolicy& policy)
      : config_(io::ReadScenarioFile(std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml",
                                     io::ScenarioUse::kConfiguration)),
        chain_(io::BuildChain(config_.robot)),
        target_(config_.scene.chessboards.front().target),
        scene_(vision::test::ChessboardScene(target_)),
        renderer_(config_.camera.model, Options()),
        taker_(chain_, MakeTargetFrontEnd(config_), policy) {}

  // T_cam_ref of the board centred at 0.5 m, shifted sideways by dx_m.
  Eigen::Isometry3d Pose(double dx_m) const {
    return vision::test::LookAt(vision::test::BoardCentre(target_),
                                vision::test::Tilt(0.2, 0.3, 0.1), 0.5, Eigen::Vector2d(dx_m, 0.0));
  }

  void Run(int frames, const std::function<std::optional<Eigen::Isometry3d>(int)>& T_cam_ref) {
    for (int i = 0; i < frames; ++i) {
      const int64_t t = FrameUtime(i);
      AddJointsUntil(t);
      const std::optional<Eigen::Isometry3d> pose = T_cam_ref(i);
      vision::GrayImage image;
      if (pose) {
        image = renderer_.Render(scene_, *pose, static_cast<uint64_t>(100 + i));
      } else {
        image.width = config_.camera.model.width;
        image.height = config_.camera.model.height;
        image.pixels.assign(static_cast<size_t>(image.width) * image.height, 90);
      }
      taker_.AddImage(vision::Encode(image, vision::PixelFormat::kGray, t));
      taker_.Process(&stations_);
    }
    AddJointsUntil(FrameUtime(frames) + 500'000);
    taker_.Process(&stations_);
  }

  const std::vector<core::Station>& stations() const { return stations_; }
  const StationTaker& taker() const { return taker_; }

 private:
  static vision::RenderOptions Options() {
    vision::RenderOptions o;
    o.supersampling = 1;
    return o;
  }
  void AddJointsUntil(int64_t t) {
    for (; joint_utime_ <= t; joint_utime_ += 4'000) {
      robot::JointState js;
      js.utime = joint_utime_;
      js.names = chain_.JointNames();
      js.positions = {0.0, -1.745, 1.745, -1.571, -1.571, 0.0};
      REQUIRE(taker_.AddJointState(js) == robot::JointRejection::kNone);
    }
  }

  io::Scenario config_;
  robot::SerialChain chain_;
  vision::ChessboardTarget target_;
  vision::Scene scene_;
  vision::Renderer renderer_;
  StationTaker taker_;
  std::vector<core::Station> stations_;
  int64_t joint_utime_ = FrameUtime(0) - 500'000;
};

// 1 mm of sideways motion per frame (about 1.2 px at 0.5 m) for 30 frames, then still.
constexpr int kMovingFrames = 30;

TEST_CASE("a target moved under a still arm gives no station until it has been still for settle_us",
          "[pipeline][tracking]") {
  auto pose_of = [](const StillArm& arm) {
    return [&arm](int i) -> std::optional<Eigen::Isometry3d> {
      return arm.Pose(0.001 * std::min(i, kMovingFrames));
    };
  };
  StationPolicy policy;
  SECTION("without tracking the arm alone is judged: a station of the moving target") {
    StillArm arm(policy);
    arm.Run(60, pose_of(arm));
    REQUIRE(arm.stations().size() == 1);
    CHECK(arm.stations().front().utime < StillArm::FrameUtime(kMovingFrames));
  }
  SECTION("with tracking: no station while it moves, one once it has been still for settle_us") {
    policy.track_target = true;
    StillArm arm(policy);
    arm.Run(60, pose_of(arm));
    const StationTakerCounters& c = arm.taker().counters();
    CHECK(c.target_moving >= kMovingFrames - 2);
    CHECK(c.tracking_lost == 0);
    REQUIRE(arm.stations().size() == 1);
    CHECK(arm.stations().front().utime >= StillArm::FrameUtime(kMovingFrames) + policy.settle_us);
    CHECK_THAT(arm.stations().front().T_cam_ref,
               test::IsometryNear(arm.Pose(0.001 * kMovingFrames), 2e-3, 1e-3));
  }
}

TEST_CASE("tracking lost on a blank frame is counted and recovers on the next full detection",
          "[pipeline][tracking]") {
  constexpr int kBlank = 20;
  StationPolicy policy;
  policy.track_target = true;
  policy.redetect_every_frames = 4;
  StillArm arm(policy);
  arm.Run(40, [&arm](int i) -> std::optional<Eigen::Isometry3d> {
    if (i == kBlank) return std::nullopt;
    return arm.Pose(0.0);
  });
  const StationTakerCounters& c = arm.taker().counters();
  CHECK(c.tracking_lost == 1);
  // Frame 0 starts the tracker, the station frame restarts it, the blank frame fails at once,
  // and frame kBlank + 4 (redetect_every_frames later) starts it again.
  CHECK(c.detections == 4);
  // Every frame but the two that a detection started (0 and kBlank + 4), the blank one, and
  // the three waiting for the next detection.
  CHECK(c.frames_tracked == 40 - 2 - 1 - 3);
  CHECK(c.stations == 1);
  CHECK(c.too_close == 1);  // the still period after the recovery: the arm has not moved
  CHECK(c.target_moving == 0);
  REQUIRE(arm.taker().LastObservationFound().has_value());
  CHECK(*arm.taker().LastObservationFound());
}

// A front end whose observations carry no points (as a targetless one would).
class NoPointsFrontEnd final : public FrontEnd {
 public:
  FrontEndObservation Observe(const vision::GrayImage&) override { return {}; }
  const char* Name() const override { return "no_points"; }
  std::unique_ptr<vision::CornerTracker> MakeTracker(const vision::CornerTrackerOptions&) const override {
    return nullptr;
  }
};

TEST_CASE("tracking needs a front end with points to track, and a valid tracker", "[pipeline][tracking]") {
  const io::Scenario config = io::ReadScenarioFile(
      std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml", io::ScenarioUse::kConfiguration);
  StationPolicy policy;
  policy.track_target = true;
  CHECK_THROWS_WITH(StationTaker(io::BuildChain(config.robot), std::make_unique<NoPointsFrontEnd>(), policy),
                    Catch::Contains("the no_points front end has no points to track"));
  policy.tracker.min_points_fraction = 2.0;
  CHECK_THROWS_WITH(StationTaker(io::BuildChain(config.robot), MakeTargetFrontEnd(config), policy),
                    Catch::Contains("tracker.min_points_fraction"));
}

TEST_CASE("the targetless point tracker takes its options from the daemon section", "[pipeline][targetless]") {
  io::Scenario config = io::ReadScenarioFile(
      std::string(HANDEYE_SOURCE_DIR) + "/config/handeyed.yaml", io::ScenarioUse::kConfiguration);
  config.daemon.points_max = 250;
  config.daemon.points_min = 120;
  config.daemon.points_window_px = 13;
  config.daemon.points_coarse_window_px = 7;
  config.daemon.points_min_corner_strength = 8.5;
  config.daemon.points_max_parallax_px = 0.6;
  const vision::PointTrackerOptions o = MakePointTrackerOptions(config);
  CHECK(o.max_tracks == 250);
  CHECK(o.min_tracks == 120);
  CHECK(o.window_px == 13);
  CHECK(o.coarse_window_px == 7);
  CHECK(o.min_corner_strength == 8.5);
  CHECK(o.max_parallax_px == 0.6);
  REQUIRE(o.camera.has_value());  // the parallax check undistorts through the configured camera
  CHECK(o.camera->fx == config.camera.model.fx);
  config.daemon.points_min_corner_strength = -1.0;  // the scenario reader refuses it; so do the options
  CHECK_THROWS_WITH(MakePointTrackerOptions(config), Catch::Contains("min_corner_strength"));
}

}  // namespace
}  // namespace handeye::pipeline
