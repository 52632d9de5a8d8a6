#include "handeye/core/motion.h"

namespace handeye::core {

Eigen::Isometry3d HandPose(Setup setup, const Eigen::Isometry3d& T_base_ee) {
  return setup == Setup::kEyeInHand ? T_base_ee : T_base_ee.inverse();
}

MotionPair MakePair(Setup setup, const Station& i, const Station& j) {
  MotionPair p;
  p.A = HandPose(setup, i.T_base_ee).inverse() * HandPose(setup, j.T_base_ee);
  p.B = i.T_cam_ref * j.T_cam_ref.inverse();
  p.segment = i.segment;
  return p;
}

std::vector<MotionPair> MakePairs(Setup setup, const std::vector<Station>& stations,
                                  PairPolicy policy) {
  std::vector<MotionPair> pairs;
  const size_t n = stations.size();
  for (size_t i = 0; i < n; ++i) {
    const size_t j_end = policy == PairPolicy::kAll ? n : std::min(n, i + 2);
    for (size_t j = i + 1; j < j_end; ++j) {
      if (stations[i].segment != stations[j].segment) continue;
      pairs.push_back(MakePair(setup, stations[i], stations[j]));
    }
  }
  return pairs;
}

}  // namespace handeye::core
