// `handeye generate`: a synthetic data set as pose files plus its ground truth, for the demo,
// the CLI tests and users who want to see the tool work before they have data.

#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "handeye/core/synthetic.h"
#include "handeye/io/atomic_file.h"
#include "handeye/io/calibration_json.h"
#include "handeye/io/pose_file.h"

namespace handeye::app {

namespace {

struct GenerateArgs {
  std::string out_dir;
  uint64_t seed = 1;
  int stations = 15;
  std::string setup = "eye-in-hand";
  double noise_scale = 1.0;
  double camera_unit_m = 1.0;
};

int RunGenerate(const GenerateArgs& args) {
  core::ProtocolOptions po;
  po.stations = args.stations;
  po.noise_scale = args.noise_scale;
  po.setup = args.setup == "eye-to-hand" ? core::Setup::kEyeToHand : core::Setup::kEyeInHand;
  const core::SyntheticDataset data = core::MakeProtocolDataset(po, args.seed);

  std::vector<io::StampedPose> robot;
  std::vector<io::StampedPose> camera;
  for (const core::Station& s : data.stations) {
    robot.push_back({s.utime, s.T_base_ee});
    Eigen::Isometry3d T_cam_ref = s.T_cam_ref;
    T_cam_ref.translation() /= args.camera_unit_m;
    camera.push_back({s.utime, T_cam_ref});
  }
  io::CalibrationReport truth;
  truth.setup = data.setup;
  truth.status = core::HandEyeSolution::Status::kFull;
  truth.message = "ground truth of handeye generate --seed " + std::to_string(args.seed);
  truth.X = data.X;
  if (args.camera_unit_m != 1.0) truth.scale = args.camera_unit_m;
  truth.observability.motion_case = core::MotionCase::kGeneral;
  truth.observability.rotation = true;
  truth.observability.translation = core::TranslationObservability::kFull;
  truth.method = "truth";

  io::CreateDirectories(args.out_dir);
  const std::string dir = args.out_dir + "/";
  const std::string what = " (OpenCV calibrateHandEye protocol, seed " + std::to_string(args.seed) +
                           ", noise x" + std::to_string(args.noise_scale) + ")";
  io::WriteFileAtomically(dir + "base_T_ee.tum", io::FormatTum(robot, "T_base_ee" + what));
  io::WriteFileAtomically(dir + "cam_T_target.tum", io::FormatTum(camera, "T_cam_target" + what));
  io::WriteFileAtomically(dir + "truth.json", io::ToJson(truth));
  std::cout << "handeye generate: " << data.stations.size() << " stations ("
            << args.setup << ") in " << args.out_dir
            << ": base_T_ee.tum, cam_T_target.tum, truth.json\n";
  return kExitFull;
}

}  // namespace

void AddGenerateCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<GenerateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "generate", "Write a synthetic data set (OpenCV calibrateHandEye protocol) as TUM pose "
                  "files plus truth.json, for trying `handeye calibrate`.");
  cmd->add_option("--out", args->out_dir, "output directory")->required();
  cmd->add_option("--seed", args->seed, "random seed")->capture_default_str();
  cmd->add_option("--stations", args->stations, "number of stations")
      ->capture_default_str()
      ->check(CLI::Range(3, 100000));
  cmd->add_option("--setup", args->setup, "eye-in-hand or eye-to-hand")
      ->capture_default_str()
      ->check(CLI::IsMember({"eye-in-hand", "eye-to-hand"}));
  cmd->add_option("--noise-scale", args->noise_scale, "multiplies the protocol's noise")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1000.0));
  cmd->add_option("--camera-unit", args->camera_unit_m,
                  "metres per camera unit: camera translations are divided by it (SfM-like "
                  "data for --scale unknown)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  SetCommandRun(cmd, exit_code, [args]() { return RunGenerate(*args); });
}

}  // namespace handeye::app
