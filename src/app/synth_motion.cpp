#include "synth_motion.h"

#include <cmath>
#include <string>

#include "handeye/core/lie.h"
#include "handeye/core/synthetic.h"
#include "handeye/io/pose_file.h"

namespace handeye::app {
namespace {

constexpr double kDegToRad = M_PI / 180.0;
// Target corners must stay this far inside the image for a detector to find them.
constexpr double kViewMarginPx = 12.0;
// Candidate draws per station before the preset gives up.
constexpr int kMaxDrawsPerStation = 200;

Eigen::Isometry3d Translation(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

// Rotation by angle about the line through `point` along `axis` (base frame).
Eigen::Isometry3d RotationAbout(const Eigen::Vector3d& point, const Eigen::Vector3d& axis,
                                double angle) {
  Eigen::Isometry3d R = Eigen::Isometry3d::Identity();
  R.linear() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  return Translation(point) * R * Translation(-point);
}

Eigen::Vector3d RandomUnitVector(uint64_t* state) {
  for (;;) {
    const Eigen::Vector3d v(2.0 * core::Uniform01(state) - 1.0, 2.0 * core::Uniform01(state) - 1.0,
                            2.0 * core::Uniform01(state) - 1.0);
    const double n = v.norm();
    if (n > 1e-3 && n <= 1.0) return v / n;
  }
}

Eigen::Vector3d RandomInBall(uint64_t* state, double radius) {
  for (;;) {
    const Eigen::Vector3d v(2.0 * core::Uniform01(state) - 1.0, 2.0 * core::Uniform01(state) - 1.0,
                            2.0 * core::Uniform01(state) - 1.0);
    if (v.norm() <= 1.0) return radius * v;
  }
}

// Two unit vectors completing v to an orthonormal basis.
void Perpendiculars(const Eigen::Vector3d& v, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  const Eigen::Vector3d helper =
      std::abs(v.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  *e1 = v.cross(helper).normalized();
  *e2 = v.cross(*e1).normalized();
}

}  // namespace

Eigen::Isometry3d WorldFrames::CameraFromRef(const Eigen::Isometry3d& T_base_ee) const {
  // Eye-in-hand: T_cam_ref = X^-1 T_base_ee^-1 T_base_ref.
  // Eye-to-hand: T_cam_ref = T_base_cam^-1 T_base_ee T_ee_ref.
  return setup == core::Setup::kEyeInHand ? X.inverse() * T_base_ee.inverse() * T_hand_ref
                                          : X.inverse() * T_base_ee * T_hand_ref;
}

Eigen::Isometry3d WorldFrames::BaseFromRef(const Eigen::Isometry3d& T_base_ee) const {
  return setup == core::Setup::kEyeInHand ? T_hand_ref : T_base_ee * T_hand_ref;
}

SceneAnchors AnchorsOf(const io::SceneConfig& scene) {
  SceneAnchors anchors;
  for (const io::ChessboardPlacement& c : scene.chessboards) {
    for (const Eigen::Vector3d& p : c.target.InnerCorners()) {
      anchors.points_ref.push_back(c.T_ref_target * p);
    }
  }
  for (const io::AprilTagPlacement& a : scene.apriltags) {
    for (const Eigen::Vector3d& p : a.target.Corners()) {
      anchors.points_ref.push_back(a.T_ref_target * p);
    }
  }
  for (const io::TexturedObject& o : scene.objects) {
    // Boxes and planes are placed by their centre.
    anchors.points_ref.push_back(o.T_ref_object.translation());
  }
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : anchors.points_ref) sum += p;
  if (!anchors.points_ref.empty()) {
    anchors.centre_ref = sum / static_cast<double>(anchors.points_ref.size());
  }
  return anchors;
}

bool AnchorsVisible(const vision::CameraModel& camera, const Eigen::Isometry3d& T_cam_ref,
                    const SceneAnchors& anchors, double margin_px) {
  for (const Eigen::Vector3d& p_ref : anchors.points_ref) {
    const Eigen::Vector3d p = T_cam_ref * p_ref;
    if (p.z() < 0.05) return false;
    // Beyond ~60 degrees off axis a strong distortion folds back; such points are out of view.
    if (std::hypot(p.x(), p.y()) > 1.8 * p.z()) return false;
    const Eigen::Vector2d uv = vision::Project(camera, p);
    if (uv.x() < margin_px || uv.y() < margin_px || uv.x() > camera.width - 1 - margin_px ||
        uv.y() > camera.height - 1 - margin_px) {
      return false;
    }
  }
  return true;
}

WorldFrames PlaceScene(const io::Scenario& scenario, const robot::SerialChain& chain,
                       const SceneAnchors& anchors) {
  WorldFrames frames;
  frames.setup = scenario.setup;
  frames.X = scenario.X;
  if (scenario.scene.has_pose) {
    frames.T_hand_ref = scenario.scene.T_hand_ref;
    return frames;
  }
  // The anchors' centre on the optical axis at view_distance_m, the scene's axes parallel to
  // the camera's: its z axis (into a board) points away from the camera.
  const Eigen::Isometry3d T_cam_ref =
      Translation(Eigen::Vector3d(0, 0, scenario.scene.view_distance_m) - anchors.centre_ref);
  const Eigen::Isometry3d T_base_ee = chain.Forward(scenario.trajectory.home);
  frames.T_hand_ref = scenario.setup == core::Setup::kEyeInHand
                          ? T_base_ee * scenario.X * T_cam_ref
                          : T_base_ee.inverse() * scenario.X * T_cam_ref;
  return frames;
}

PlannedMotion PlanMotion(const io::Scenario& scenario, const robot::SerialChain& chain,
                         const WorldFrames& frames, const SceneAnchors& anchors) {
  const io::TrajectoryConfig& traj = scenario.trajectory;
  PlannedMotion plan;
  if (traj.preset == io::MotionPreset::kNone) {
    plan.waypoints = traj.waypoints;
    return plan;
  }
  robot::JointWaypoint home;
  home.q = traj.home;
  home.move_s = traj.move_s;
  home.dwell_s = traj.dwell_s;
  plan.waypoints.push_back(home);

  const Eigen::Isometry3d T0 = chain.Forward(traj.home);
  if (!AnchorsVisible(scenario.camera.model, frames.CameraFromRef(T0), anchors, kViewMarginPx)) {
    throw io::InputError({{scenario.path, 0,
                           std::string("trajectory preset ") + io::ToString(traj.preset) +
                               ": the scene is not in view at home (check scene.pose or "
                               "trajectory.home)"}});
  }
  const Eigen::Isometry3d T_base_cam0 =
      frames.setup == core::Setup::kEyeInHand ? T0 * frames.X : frames.X;
  const Eigen::Vector3d centre = frames.BaseFromRef(T0) * anchors.centre_ref;
  const Eigen::Vector3d view = (centre - T_base_cam0.translation()).normalized();
  Eigen::Vector3d e1, e2;
  Perpendiculars(view, &e1, &e2);
  const double max_angle = traj.max_angle_deg * kDegToRad;
  const double max_t = traj.max_translation_m;
  uint64_t state = scenario.seed ^ 0x5eed0f5a7a7105ULL;

  // Candidate flange pose number `draw` (0, 1, ...) of station i; later draws shrink the
  // motion so that a hard station still finds a view.
  auto candidate = [&](int i, int draw) -> Eigen::Isometry3d {
    const double shrink = std::pow(0.97, draw);
    const double angle = max_angle * shrink;
    const double n = static_cast<double>(traj.stations);
    switch (traj.preset) {
      case io::MotionPreset::kGeneral: {
        const Eigen::Vector3d axis = RandomUnitVector(&state);
        const double a = angle * (0.3 + 0.7 * core::Uniform01(&state));
        return Translation(RandomInBall(&state, max_t * shrink)) *
               RotationAbout(centre, axis, a) * T0;
      }
      case io::MotionPreset::kPureTranslation:
        return Translation(RandomInBall(&state, max_t * shrink)) * T0;
      case io::MotionPreset::kPureRotation: {
        // A hand motion without translation. Eye-in-hand, A = T_base_ee(i)^-1 T_base_ee(j):
        // rotations about the flange origin, T0 R. Eye-to-hand, A = T_base_ee(i)
        // T_base_ee(j)^-1: rotations about the base origin, R T0 (the flange swings about
        // the base, the target with it).
        Eigen::Isometry3d R = Eigen::Isometry3d::Identity();
        R.linear() = core::ExpSO3(RandomUnitVector(&state) *
                                  (angle * (0.3 + 0.7 * core::Uniform01(&state))));
        return frames.setup == core::Setup::kEyeInHand ? T0 * R : R * T0;
      }
      case io::MotionPreset::kSingleAxis: {
        // Angles spread evenly over [-max, max] with a little jitter, each a rotation about
        // the base axis through the scene centre followed by a translation orthogonal to the
        // axis: planar motion, Table 1's third case. The translations make the screw axes
        // distinct parallel lines; without them every motion would turn about one line and
        // the rotation about it would not be determined either.
        const double u = n > 1 ? static_cast<double>(i) / (n - 1.0) : 0.5;
        const double a = angle * (2.0 * u - 1.0) + 0.1 * angle / n * (core::Uniform01(&state) - 0.5);
        Eigen::Vector3d p1, p2;
        Perpendiculars(traj.axis, &p1, &p2);
        const double phi = 2.0 * M_PI * core::Uniform01(&state);
        const double r = max_t * shrink * std::sqrt(core::Uniform01(&state));
        return Translation(r * (std::cos(phi) * p1 + std::sin(phi) * p2)) *
               RotationAbout(centre, traj.axis, a) * T0;
      }
      case io::MotionPreset::kCalibrationRoutine: {
        // Two rings of orbit directions about the scene centre, alternating roll about the
        // line of sight and distance: well spread rotation axes, like a hand-taught routine.
        const int ring = i % 2;
        const double tilt = angle * (ring == 0 ? 0.55 : 1.0);
        const double azimuth = 2.0 * M_PI * (static_cast<double>(i) + 0.5 * ring) / n +
                               0.2 * (core::Uniform01(&state) - 0.5);
        const Eigen::Vector3d orbit_axis = std::cos(azimuth) * e1 + std::sin(azimuth) * e2;
        const double roll = (i % 4 < 2 ? 0.5 : -0.5) * angle;
        const double along = max_t * shrink * static_cast<double>(i % 3 - 1);
        return Translation(along * view) * RotationAbout(centre, view, roll) *
               RotationAbout(centre, orbit_axis, tilt) * T0;
      }
      case io::MotionPreset::kNone: break;
    }
    return T0;
  };

  Eigen::VectorXd q_prev = traj.home;
  for (int i = 0; i < traj.stations; ++i) {
    bool found = false;
    for (int draw = 0; draw < kMaxDrawsPerStation && !found; ++draw) {
      const Eigen::Isometry3d T_base_ee = candidate(i, draw);
      if (!AnchorsVisible(scenario.camera.model, frames.CameraFromRef(T_base_ee), anchors,
                          kViewMarginPx)) {
        ++plan.redraws;
        continue;
      }
      robot::IkResult ik = chain.InverseKinematics(T_base_ee, q_prev);
      if (!ik.converged) ik = chain.InverseKinematics(T_base_ee, traj.home);
      if (!ik.converged) {
        ++plan.redraws;
        continue;
      }
      robot::JointWaypoint wp;
      wp.q = ik.q;
      wp.move_s = traj.move_s;
      wp.dwell_s = traj.dwell_s;
      plan.waypoints.push_back(wp);
      q_prev = ik.q;
      found = true;
    }
    if (!found) {
      throw io::InputError(
          {{scenario.path, 0,
            std::string("trajectory preset ") + io::ToString(traj.preset) +
                ": no reachable station " + std::to_string(i + 1) +
                " keeps the scene in view after " + std::to_string(kMaxDrawsPerStation) +
                " draws; reduce max_angle_deg / max_translation_m or move home"}});
    }
  }
  return plan;
}

}  // namespace handeye::app
