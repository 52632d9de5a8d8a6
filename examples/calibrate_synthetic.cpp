// Calibrates a synthetic data set with the installed handeye libraries: the OpenCV
// calibrateHandEye protocol (core::MakeProtocolDataset), the on-line linear estimator
// (core::IncrementalEstimator) and the maximum-likelihood refinement (core::RefineHandEye);
// then writes the stations as TUM pose files and reads them back with io::ReadPoseFile, the
// way a calibration from recorded files starts.
//
//   calibrate_synthetic [--stations N] [--seed S] [--out DIR]
// Exit status 0 when X is determined and the refined estimate is within 2 degrees and 5 cm of
// the truth (the protocol's noise gives about 0.1 degree and 1 cm), 1 otherwise.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "handeye/core/incremental_estimator.h"
#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/core/refinement.h"
#include "handeye/core/synthetic.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/pose_file.h"

namespace {

using handeye::core::Station;

// Rotation (degrees) and translation (millimetres) between an estimate and the truth.
void PrintError(const char* what, const Eigen::Isometry3d& X, const Eigen::Isometry3d& truth) {
  const double rot_deg =
      handeye::core::RotationAngle(truth.linear().transpose() * X.linear()) * 180.0 / M_PI;
  const double trans_mm = (truth.translation() - X.translation()).norm() * 1000.0;
  std::printf("  %-8s rotation error %.4f deg, translation error %.3f mm\n", what, rot_deg,
              trans_mm);
}

}  // namespace

int main(int argc, char** argv) {
  int stations = 10;
  uint64_t seed = 1;
  std::string out = (std::filesystem::temp_directory_path() / "handeye_example").string();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--stations") {
      stations = std::atoi(argv[i + 1]);
    } else if (flag == "--seed") {
      seed = std::strtoull(argv[i + 1], nullptr, 10);
    } else if (flag == "--out") {
      out = argv[i + 1];
    } else {
      std::cerr << "usage: calibrate_synthetic [--stations N] [--seed S] [--out DIR]\n";
      return 2;
    }
  }

  // A data set of the OpenCV protocol: noisy stations and the true X.
  handeye::core::ProtocolOptions protocol;
  protocol.stations = stations;
  const handeye::core::SyntheticDataset data = handeye::core::MakeProtocolDataset(protocol, seed);

  // The stations as pose files, read back as a user's recordings would be.
  std::filesystem::create_directories(out);
  std::vector<handeye::io::StampedPose> robot, camera;
  for (const Station& s : data.stations) {
    robot.push_back({s.utime, s.T_base_ee});
    camera.push_back({s.utime, s.T_cam_ref});
  }
  const std::string robot_path = out + "/base_T_ee.tum";
  const std::string camera_path = out + "/cam_T_target.tum";
  handeye::io::WriteFileAtomically(robot_path, handeye::io::FormatTum(robot, "T_base_ee"));
  handeye::io::WriteFileAtomically(camera_path, handeye::io::FormatTum(camera, "T_cam_target"));
  const std::vector<handeye::io::StampedPose> robot_read =
      handeye::io::ReadPoseFile(robot_path, handeye::io::PoseFormat::kTum);
  const std::vector<handeye::io::StampedPose> camera_read =
      handeye::io::ReadPoseFile(camera_path, handeye::io::PoseFormat::kTum);
  std::vector<Station> read;
  for (size_t i = 0; i < robot_read.size() && i < camera_read.size(); ++i) {
    Station s;
    s.utime = robot_read[i].utime;
    s.T_base_ee = robot_read[i].T;
    s.T_cam_ref = camera_read[i].T;
    read.push_back(s);
  }
  std::printf("calibrate_synthetic: %zu stations (seed %llu), pose files in %s\n", read.size(),
              static_cast<unsigned long long>(seed), out.c_str());

  // The linear solution, accumulated pair by pair as the daemon does.
  handeye::core::IncrementalEstimator estimator;
  for (const handeye::core::MotionPair& pair :
       handeye::core::MakePairs(data.setup, read, handeye::core::PairPolicy::kAll)) {
    estimator.AddPair(pair);
  }
  const handeye::core::HandEyeSolution linear = estimator.Solve();
  std::printf("  motions: %s, status %s\n",
              handeye::core::ToString(linear.observability.motion_case),
              handeye::core::ToString(linear.status));
  if (linear.status != handeye::core::HandEyeSolution::Status::kFull) {
    std::cerr << "calibrate_synthetic: the motions do not determine X: " << linear.message << "\n";
    return 1;
  }
  PrintError("linear", linear.X, data.X);

  // Maximum likelihood over the stations, from the linear solution.
  const handeye::core::RefinementResult refined = handeye::core::RefineHandEye(
      read, data.setup, linear.X, linear.scales, handeye::core::RefinementOptions());
  if (!refined.usable()) {
    std::cerr << "calibrate_synthetic: refinement failed: " << refined.message << "\n";
    return 1;
  }
  PrintError("refined", refined.X, data.X);
  const double rot_deg =
      handeye::core::RotationAngle(data.X.linear().transpose() * refined.X.linear()) * 180.0 / M_PI;
  const double trans_m = (data.X.translation() - refined.X.translation()).norm();
  return rot_deg < 2.0 && trans_m < 0.05 ? 0 : 1;
}
