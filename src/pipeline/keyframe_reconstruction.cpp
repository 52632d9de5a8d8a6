#include "handeye/pipeline/keyframe_reconstruction.h"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

namespace handeye::pipeline {

KeyframeReconstruction::KeyframeReconstruction(const vision::CameraModel& camera,
                                               const vision::ReconstructionOptions& options,
                                               int max_stations)
    : rec_(camera, options), max_stations_(max_stations) {
  if (max_stations < 3) throw std::invalid_argument("max_stations must be >= 3");
}

void KeyframeReconstruction::Add(const Keyframe& keyframe) {
  utimes_.push_back(keyframe.utime);
  hand_.push_back(keyframe.T_base_ee);
  rec_.Add(keyframe.tracks);
}

void KeyframeReconstruction::Finish() { rec_.Finish(); }

std::vector<int> KeyframeReconstruction::PosedPerSegment() const {
  const vision::Reconstruction& r = rec_.result();
  std::vector<int> posed(static_cast<size_t>(r.segments), 0);
  for (const vision::KeyframePose& kp : r.keyframes) {
    if (kp.posed) ++posed[static_cast<size_t>(kp.segment)];
  }
  return posed;
}

int KeyframeReconstruction::UsedSegment() const {
  const std::vector<int> posed = PosedPerSegment();
  if (posed.empty()) return -1;
  return static_cast<int>(std::max_element(posed.begin(), posed.end()) - posed.begin());
}

std::vector<core::Station> KeyframeReconstruction::Stations() const {
  const vision::Reconstruction& r = rec_.result();
  const int used = UsedSegment();
  std::vector<core::Station> out;
  for (size_t k = 0; k < r.keyframes.size(); ++k) {
    const vision::KeyframePose& kp = r.keyframes[k];
    if (!kp.posed || kp.segment != used) continue;
    core::Station s;
    s.utime = utimes_[k];
    s.T_base_ee = hand_[k];
    s.T_cam_ref = kp.T_cam_world;
    s.segment = 0;
    out.push_back(s);
  }
  if (static_cast<int>(out.size()) > max_stations_) {
    out.erase(out.begin(), out.end() - max_stations_);
  }
  return out;
}

std::vector<std::string> KeyframeReconstruction::Notes() const {
  const std::vector<int> posed = PosedPerSegment();
  const int used = UsedSegment();
  std::vector<std::string> notes;
  for (int seg = 0; seg < static_cast<int>(posed.size()); ++seg) {
    if (seg == used) continue;
    notes.push_back("segment " + std::to_string(seg) + " (" + std::to_string(posed[static_cast<size_t>(seg)]) +
                    " keyframes) not used: the refinement has one reference frame, and segment " +
                    std::to_string(used) + " has the most keyframes");
  }
  return notes;
}

}  // namespace handeye::pipeline
