// The synthetic world of `handeye synth`: a simulated robot carrying (or facing) a simulated
// camera, recorded as a real LCM log plus its ground truth.

#include "synth_world.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <system_error>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "handeye/core/synthetic.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/robot/joint_trajectory.h"
#include "handeye/robot/kinematics.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/renderer.h"
#include "handeye/vision/scene.h"
#include "synth_motion.h"

namespace handeye::app {
namespace {

using Json = nlohmann::ordered_json;

// Texels per chessboard square and per AprilTag bit: fine enough that a square seen at
// 0.3 m still has more texels than pixels, so the mip-mapping, not the texture, limits detail.
constexpr int kChessboardTexelsPerSquare = 64;
constexpr int kAprilTagTexelsPerBit = 16;
// Per bit of a board's smallest tag: 0.3 mm for the 1 cm bits of 8 cm tags.
constexpr int kAprilTagBoardTexelsPerBit = 32;
constexpr int kRandomTextureTexels = 1024;
// A synthetic log is for tests and demos: an hour at 30 fps is far beyond any of them, and
// what a scenario typo (minutes for seconds) would otherwise fill the disk with.
constexpr double kMaxFrames = 108'000;
constexpr double kMaxJointStates = 3.6e6;

// Independent, reproducible random streams for the different kinds of noise.
uint64_t StreamSeed(uint64_t seed, uint64_t stream) {
  return seed * 0x9E3779B97F4A7C15ULL + stream * 0xD1B54A32D192ED03ULL + 1;
}

vision::Scene BuildScene(const io::SceneConfig& config) {
  vision::Scene scene;
  scene.background = static_cast<uint8_t>(config.background);
  // A target's quad (in the target's frame) with its texture, placed at T_ref_target.
  auto add = [&scene](const auto& target, vision::Texture texture,
                      const Eigen::Isometry3d& T_ref_target) {
    vision::TexturedQuad quad =
        target.Quad(std::make_shared<const vision::Texture>(std::move(texture)));
    quad.T_ref_quad = T_ref_target * quad.T_ref_quad;
    scene.quads.push_back(quad);
  };
  for (const io::ChessboardPlacement& c : config.chessboards) {
    add(c.target, vision::MakeChessboardTexture(c.target, kChessboardTexelsPerSquare),
        c.T_ref_target);
  }
  for (const io::AprilTagPlacement& a : config.apriltags) {
    add(a.target, vision::MakeAprilTagTexture(a.target.id, kAprilTagTexelsPerBit), a.T_ref_target);
  }
  for (const io::AprilTagBoardPlacement& b : config.apriltag_boards) {
    add(b.board, vision::MakeAprilTagBoardTexture(b.board, kAprilTagBoardTexelsPerBit),
        b.T_ref_board);
  }
  for (const io::TexturedObject& o : config.objects) {
    auto texture = std::make_shared<const vision::Texture>(
        vision::MakeRandomTexture(kRandomTextureTexels, kRandomTextureTexels, o.texture_seed));
    if (o.is_box) {
      scene.AddBox(o.T_ref_object, o.size_m, texture);
    } else {
      // A plane is given by its centre; the quad's frame has its origin at a corner.
      Eigen::Isometry3d T_object_quad = Eigen::Isometry3d::Identity();
      T_object_quad.translation() = Eigen::Vector3d(-o.size_m.x() / 2, -o.size_m.y() / 2, 0);
      scene.quads.push_back({o.T_ref_object * T_object_quad, o.size_m.x(), o.size_m.y(), texture});
    }
  }
  return scene;
}

// The scene for placing and planning: every tag of a board also as a single AprilTag, so that
// its corners are anchors (must stay in view) like those of the single tags.
io::SceneConfig WithBoardTagsAsTags(io::SceneConfig config) {
  for (const io::AprilTagBoardPlacement& b : config.apriltag_boards) {
    for (const vision::AprilTagBoardTag& tag : b.board.tags) {
      config.apriltags.push_back({vision::AprilTagTarget{tag.id, tag.size_m}, b.T_ref_board * tag.T_board_tag});
    }
  }
  return config;
}

Json PoseJson(const Eigen::Isometry3d& T) {
  Eigen::Quaterniond q(T.linear());
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d t = T.translation();
  return Json{{"translation_m", {t.x(), t.y(), t.z()}},
              {"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

Json VectorJson(const Eigen::VectorXd& v) {
  Json array = Json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) array.push_back(v[i]);
  return array;
}

int64_t Utime(double t_s) { return kSynthStartUtime + std::llround(t_s * 1e6); }

}  // namespace

SynthSummary SynthesizeWorld(const io::Scenario& input, const std::string& out_dir) {
  const robot::SerialChain chain = io::BuildChain(input.robot);
  io::Scenario scenario = input;
  io::ResolveTrajectory(chain, &scenario);
  scenario.camera.model.Validate();
  scenario.camera.render.Validate();
  // The parser bounds these; a scenario built in code gets the same protection.
  if (!(scenario.joint_states.rate_hz > 0.0) || !(scenario.camera.frame_rate_hz > 0.0)) {
    throw std::invalid_argument("joint_states.rate_hz and camera.frame_rate_hz must be > 0");
  }
  const Eigen::Index n = chain.JointCount();

  const SceneAnchors anchors = AnchorsOf(WithBoardTagsAsTags(scenario.scene));
  const WorldFrames frames = PlaceScene(scenario, chain, anchors);
  const PlannedMotion plan = PlanMotion(scenario, chain, frames, anchors);
  const robot::JointTrajectory trajectory(plan.waypoints, scenario.trajectory.profile);
  if (trajectory.DurationS() * scenario.camera.frame_rate_hz > kMaxFrames ||
      trajectory.DurationS() * scenario.joint_states.rate_hz > kMaxJointStates) {
    throw std::invalid_argument("the trajectory lasts " + std::to_string(trajectory.DurationS()) +
                                " s: more than " + std::to_string(kMaxFrames) + " frames or " +
                                std::to_string(kMaxJointStates) + " joint states");
  }
  const vision::Scene scene = BuildScene(scenario.scene);
  const vision::Renderer renderer(scenario.camera.model, scenario.camera.render);

  io::CreateDirectories(out_dir);
  SynthSummary summary;
  summary.log_path = (std::filesystem::path(out_dir) / "synth.lcm").string();
  summary.truth_path = (std::filesystem::path(out_dir) / "truth.json").string();
  summary.duration_s = trajectory.DurationS();
  summary.waypoints = static_cast<int>(plan.waypoints.size());
  summary.redraws = plan.redraws;

  const std::string log_tmp = summary.log_path + ".tmp";
  // The log is written to a temporary and renamed last: a failure leaves no partial output.
  struct RemoveUnlessKept {
    std::string path;
    bool keep = false;
    ~RemoveUnlessKept() {
      std::error_code ignored;
      if (!keep) std::filesystem::remove(path, ignored);
    }
  } tmp_guard{log_tmp};
  io::LogWriter log(log_tmp);
  uint64_t encoder_state = StreamSeed(scenario.seed, 1);
  uint64_t camera_state = StreamSeed(scenario.seed, 2);

  robot::JointState js;
  js.names = chain.JointNames();
  js.positions.resize(static_cast<size_t>(n));
  js.velocities.resize(static_cast<size_t>(n));
  js.efforts.assign(static_cast<size_t>(n), 0.0);

  Json truth_frames = Json::array();
  std::vector<double> render_ms;
  const double joint_period = 1.0 / scenario.joint_states.rate_hz;
  const double frame_period = 1.0 / scenario.camera.frame_rate_hz;
  int64_t next_joint = 0;
  int64_t next_frame = 0;
  const std::vector<std::pair<double, double>> rests = trajectory.RestIntervals();
  for (;;) {
    const double t_joint = static_cast<double>(next_joint) * joint_period;
    const double t_frame = static_cast<double>(next_frame) * frame_period;
    const bool joints_left = t_joint <= summary.duration_s;
    const bool frames_left = t_frame <= summary.duration_s;
    if (!joints_left && !frames_left) break;
    // Events in time order; at equal times the joint state first, as a driver at a higher
    // rate would usually deliver it.
    if (joints_left && (!frames_left || t_joint <= t_frame)) {
      const Eigen::VectorXd q = trajectory.Position(t_joint);
      const Eigen::VectorXd dq = trajectory.Velocity(t_joint);
      js.utime = Utime(t_joint);
      for (Eigen::Index j = 0; j < n; ++j) {
        js.positions[static_cast<size_t>(j)] =
            q[j] + scenario.joint_states.encoder_noise_rad * core::StandardNormal(&encoder_state);
        js.velocities[static_cast<size_t>(j)] = dq[j];
      }
      const std::vector<uint8_t> bytes = io::EncodeJointState(js);
      log.Write(js.utime, scenario.joint_states.channel, bytes.data(), bytes.size());
      ++summary.joint_states;
      ++next_joint;
      continue;
    }
    // One frame, exposed at t_frame (robot clock), stamped on the camera clock.
    const Eigen::VectorXd q = trajectory.Position(t_frame);
    const Eigen::Isometry3d T_base_ee = chain.Forward(q);
    const Eigen::Isometry3d T_cam_ref = frames.CameraFromRef(T_base_ee);
    // Relative exposure of this frame; a flicker can dim a frame but never make it negative.
    const double gain =
        std::max(0.05, 1.0 + scenario.camera.exposure_noise * core::StandardNormal(&camera_state));
    const bool dropped = core::Uniform01(&camera_state) < scenario.camera.drop_probability;
    const int64_t camera_utime = Utime(t_frame) + scenario.camera.clock_offset_us;
    bool still = false;
    for (const auto& rest : rests) still = still || (t_frame >= rest.first && t_frame <= rest.second);
    if (!dropped) {
      const auto start = std::chrono::steady_clock::now();
      const vision::GrayImage image =
          renderer.Render(scene, T_cam_ref, StreamSeed(scenario.seed, 1000 + next_frame), gain);
      render_ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
      const vision::EncodedImage encoded = vision::Encode(image, scenario.camera.format, camera_utime,
                                                          scenario.camera.jpeg_quality);
      const std::vector<uint8_t> bytes = io::EncodeImage(encoded);
      log.Write(Utime(t_frame), scenario.camera.channel, bytes.data(), bytes.size());
      ++summary.images;
    } else {
      ++summary.dropped_frames;
    }
    truth_frames.push_back(Json{{"index", next_frame},
                                {"utime", camera_utime},
                                {"robot_utime", Utime(t_frame)},
                                {"dropped", dropped},
                                {"still", still},
                                {"q", VectorJson(q)},
                                {"T_base_ee", PoseJson(T_base_ee)},
                                {"T_cam_ref", PoseJson(T_cam_ref)}});
    ++next_frame;
  }
  log.Close();

  // truth.json: the schema of `handeye calibrate --output` (so `calibrate --truth` reads it)
  // plus what only a simulation knows, under "synth".
  io::CalibrationReport report;
  report.setup = scenario.setup;
  report.status = core::HandEyeSolution::Status::kFull;
  report.message = "ground truth of handeye synth " + scenario.path;
  report.X = scenario.X;
  report.method = "truth";
  report.observability.motion_case = core::MotionCase::kGeneral;
  report.observability.rotation = true;
  report.observability.translation = core::TranslationObservability::kFull;
  Json truth = Json::parse(io::ToJson(report));
  Json rest_json = Json::array();
  for (const auto& rest : rests) {
    rest_json.push_back({{"start_utime", Utime(rest.first)}, {"end_utime", Utime(rest.second)}});
  }
  Json waypoints = Json::array();
  for (const robot::JointWaypoint& wp : plan.waypoints) {
    waypoints.push_back({{"q", VectorJson(wp.q)}, {"move_s", wp.move_s}, {"dwell_s", wp.dwell_s}});
  }
  const auto& cam = scenario.camera.model;
  truth["synth"] = Json{
      {"seed", scenario.seed},
      {"preset", io::ToString(scenario.trajectory.preset)},
      {scenario.setup == core::Setup::kEyeInHand ? "T_base_ref" : "T_ee_ref",
       PoseJson(frames.T_hand_ref)},
      {"camera", {{"width", cam.width}, {"height", cam.height}, {"fx", cam.fx}, {"fy", cam.fy},
                  {"cx", cam.cx}, {"cy", cam.cy}, {"distortion", VectorJson(cam.distortion)}}},
      {"clock_offset_us", scenario.camera.clock_offset_us},
      {"channels", {{"joint_states", scenario.joint_states.channel},
                    {"images", scenario.camera.channel}}},
      {"start_utime", kSynthStartUtime},
      {"duration_s", summary.duration_s},
      {"joint_names", chain.JointNames()},
      {"counts", {{"joint_states", summary.joint_states}, {"images", summary.images},
                  {"dropped_frames", summary.dropped_frames}}},
      {"waypoints", waypoints},
      {"rest_intervals", rest_json},
      {"frames", truth_frames},
      {"scenario", scenario.text}};
  io::WriteFileAtomically(summary.truth_path, truth.dump(1) + "\n");
  std::error_code renamed;
  std::filesystem::rename(log_tmp, summary.log_path, renamed);
  if (renamed) throw io::IoError("rename", summary.log_path, renamed.value());
  tmp_guard.keep = true;

  if (!render_ms.empty()) {
    std::nth_element(render_ms.begin(), render_ms.begin() + render_ms.size() / 2, render_ms.end());
    summary.render_ms_median = render_ms[render_ms.size() / 2];
  }
  return summary;
}

}  // namespace handeye::app
