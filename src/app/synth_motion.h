#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/motion.h"
#include "handeye/io/scenario_file.h"
#include "handeye/robot/joint_trajectory.h"
#include "handeye/robot/kinematics.h"
#include "handeye/vision/camera_model.h"

namespace handeye::app {

/// Where the world's fixed frames are, once the scene is placed.
struct WorldFrames {
  core::Setup setup = core::Setup::kEyeInHand;
  /// T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand).
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  /// T_base_ref (eye-in-hand) or T_ee_ref (eye-to-hand).
  Eigen::Isometry3d T_hand_ref = Eigen::Isometry3d::Identity();

  /// The camera's view of the scene frame when the flange is at T_base_ee.
  Eigen::Isometry3d CameraFromRef(const Eigen::Isometry3d& T_base_ee) const;
  /// The scene frame in the robot base when the flange is at T_base_ee.
  Eigen::Isometry3d BaseFromRef(const Eigen::Isometry3d& T_base_ee) const;
};

/// Points of the scene (ref frame) that a station must keep in view: every target corner, and
/// every textured object's centre. `centre_ref` is the point the presets turn about.
struct SceneAnchors {
  std::vector<Eigen::Vector3d> points_ref;
  Eigen::Vector3d centre_ref = Eigen::Vector3d::Zero();
};
SceneAnchors AnchorsOf(const io::SceneConfig& scene);

/// True when every anchor is in front of the camera and projects at least margin_px inside
/// the image.
bool AnchorsVisible(const vision::CameraModel& camera, const Eigen::Isometry3d& T_cam_ref,
                    const SceneAnchors& anchors, double margin_px);

/// The scene frame: as the scenario gives it, or view_distance_m in front of the camera at
/// home with the anchors' centre on the optical axis, the scene's z axis pointing away.
WorldFrames PlaceScene(const io::Scenario& scenario, const robot::SerialChain& chain,
                       const SceneAnchors& anchors);

/// The joint waypoints of the scenario's trajectory: the explicit ones (preset none), or home
/// followed by the preset's stations, each found by IK from the previous one and redrawn until
/// the scene stays in view. Throws io::InputError naming the scenario file, the preset and
/// the station when no reachable view is found, or when the scene is not in view at home.
struct PlannedMotion {
  std::vector<robot::JointWaypoint> waypoints;
  int redraws = 0;  ///< candidate stations discarded (unreachable or scene out of view)
};
PlannedMotion PlanMotion(const io::Scenario& scenario, const robot::SerialChain& chain,
                         const WorldFrames& frames, const SceneAnchors& anchors);

}  // namespace handeye::app
