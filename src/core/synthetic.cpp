#include "handeye/core/synthetic.h"

#include <cmath>

#include "handeye/core/lie.h"

namespace handeye::core {

double Uniform01(uint64_t* state) {
  // SplitMix64: tiny, seedable from any integer, and identical on every platform.
  uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * (1.0 / 9007199254740992.0);
}

double StandardNormal(uint64_t* state) {
  const double u1 = 1.0 - Uniform01(state);  // in (0, 1]
  const double u2 = Uniform01(state);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

namespace {

double UniformIn(uint64_t* state, double lo, double hi) { return lo + (hi - lo) * Uniform01(state); }

double RandomSign(uint64_t* state) { return Uniform01(state) < 0.5 ? -1.0 : 1.0; }

Eigen::Vector3d RandomUnit(uint64_t* state) {
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(UniformIn(state, -1, 1), UniformIn(state, -1, 1), UniformIn(state, -1, 1));
  } while (v.norm() < 1e-3);
  return v.normalized();
}

Eigen::Vector3d NormalVector(uint64_t* state, double sigma) {
  return sigma * Eigen::Vector3d(StandardNormal(state), StandardNormal(state), StandardNormal(state));
}

// Noise as the OpenCV protocol adds it: to the Rodrigues vector and to the translation.
Eigen::Isometry3d AddPoseNoise(const Eigen::Isometry3d& T, uint64_t* state, double rot_sigma,
                               double trans_sigma) {
  if (rot_sigma == 0.0 && trans_sigma == 0.0) return T;
  const Eigen::Vector3d w = LogSO3(T.linear()) + NormalVector(state, rot_sigma);
  return MakeIsometry(w, T.translation() + NormalVector(state, trans_sigma));
}

// Builds measured stations from hand poses H_i, given X and Z: C_i = X^-1 H_i^-1 Z.
void FillStations(SyntheticDataset* data, const std::vector<Eigen::Isometry3d>& hand_poses,
                  uint64_t* state, double robot_rot, double robot_trans, double camera_rot,
                  double camera_trans, double camera_unit_m) {
  for (size_t i = 0; i < hand_poses.size(); ++i) {
    Station truth;
    truth.utime = static_cast<int64_t>(i) * 1000000;
    truth.T_base_ee = HandPose(data->setup, hand_poses[i]);  // HandPose is an involution
    truth.T_cam_ref = data->X.inverse() * hand_poses[i].inverse() * data->Z;
    Station measured = truth;
    measured.T_base_ee = AddPoseNoise(truth.T_base_ee, state, robot_rot, robot_trans);
    measured.T_cam_ref = AddPoseNoise(truth.T_cam_ref, state, camera_rot, camera_trans);
    measured.T_cam_ref.translation() /= camera_unit_m;
    truth.T_cam_ref.translation() /= camera_unit_m;
    data->truth.push_back(truth);
    data->stations.push_back(measured);
  }
}

}  // namespace

Eigen::Isometry3d RandomProtocolPose(uint64_t* state, double min_angle, double max_angle,
                                     double min_t, double max_t) {
  const Eigen::Vector3d axis = RandomUnit(state);
  const double angle = RandomSign(state) * UniformIn(state, min_angle, max_angle);
  Eigen::Vector3d t;
  for (int k = 0; k < 3; ++k) t(k) = RandomSign(state) * UniformIn(state, min_t, max_t);
  return MakeIsometry(angle * axis, t);
}

SyntheticDataset MakeProtocolDataset(const ProtocolOptions& o, uint64_t seed) {
  uint64_t state = seed;
  SyntheticDataset data;
  data.setup = o.setup;
  data.X = RandomProtocolPose(&state, o.x_min_angle_rad, o.x_max_angle_rad, o.x_min_trans_m,
                              o.x_max_trans_m);
  data.Z = RandomProtocolPose(&state, o.target_min_angle_rad, o.target_max_angle_rad,
                              o.target_min_trans_m, o.target_max_trans_m);
  std::vector<Eigen::Isometry3d> hands;
  for (int i = 0; i < o.stations; ++i) {
    hands.push_back(RandomProtocolPose(&state, o.gripper_min_angle_rad, o.gripper_max_angle_rad,
                                       o.gripper_min_trans_m, o.gripper_max_trans_m));
  }
  const double k = o.noise_scale;
  FillStations(&data, hands, &state, k * o.robot_rot_noise_rad, k * o.robot_trans_noise_m,
               k * o.camera_rot_noise_rad, k * o.camera_trans_noise_m, 1.0);
  return data;
}

SyntheticDataset MakeFamilyDataset(const FamilyOptions& o, uint64_t seed) {
  uint64_t state = seed;
  SyntheticDataset data;
  data.setup = o.setup;
  data.X = RandomProtocolPose(&state, 0.2, 0.9, 0.02, 0.2);
  data.Z = RandomProtocolPose(&state, 0.1, 1.0, 0.3, 1.0);
  const Eigen::Isometry3d H0 = RandomProtocolPose(&state, 0.1, 0.8, 0.3, 0.8);
  const Eigen::Vector3d axis = o.axis.normalized();
  std::vector<Eigen::Isometry3d> hands;
  for (int i = 0; i < o.stations; ++i) {
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    const double angle = UniformIn(&state, -o.max_angle_rad, o.max_angle_rad);
    const Eigen::Vector3d dt(UniformIn(&state, -o.max_trans_m, o.max_trans_m),
                             UniformIn(&state, -o.max_trans_m, o.max_trans_m),
                             UniformIn(&state, -o.max_trans_m, o.max_trans_m));
    switch (o.family) {
      case MotionFamily::kGeneral: w = angle * RandomUnit(&state); t = dt; break;
      case MotionFamily::kPureTranslation: t = dt; break;
      case MotionFamily::kPureRotation: w = angle * RandomUnit(&state); break;
      case MotionFamily::kSingleAxis: w = angle * axis; t = dt; break;
    }
    // Motions are applied in the hand frame so that A = H_i^-1 H_j keeps the family's form.
    hands.push_back(H0 * MakeIsometry(w, t));
  }
  FillStations(&data, hands, &state, o.rot_noise_rad, o.trans_noise_m, o.rot_noise_rad,
               o.trans_noise_m, o.camera_unit_m);
  return data;
}

}  // namespace handeye::core
