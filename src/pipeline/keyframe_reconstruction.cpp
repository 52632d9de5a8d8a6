#include "handeye/pipeline/keyframe_reconstruction.h"

#include <algorithm>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "handeye/core/kronecker_accumulator.h"
#include "handeye/core/refinement.h"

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
  while (utimes_.size() > rec_.result().keyframes.size()) {  // the forgotten ones
    utimes_.pop_front();
    hand_.pop_front();
  }
}

void KeyframeReconstruction::Finish() { rec_.Finish(); }

void KeyframeReconstruction::UpdateCovariance() { rec_.UpdateCovariance(); }

std::vector<int> KeyframeReconstruction::PosedPerSegment() const {
  const vision::Reconstruction& r = rec_.result();
  std::vector<int> posed(static_cast<size_t>(r.segments), 0);
  for (const vision::KeyframePose& kp : r.keyframes) {
    if (kp.posed) ++posed[static_cast<size_t>(kp.segment)];
  }
  return posed;
}

std::vector<core::Station> KeyframeReconstruction::Stations() const {
  const vision::Reconstruction& r = rec_.result();
  const std::vector<int> posed = PosedPerSegment();
  // The newest kMaxSegments segments that can be fitted, ...
  std::vector<int> candidates;
  for (int seg = static_cast<int>(posed.size()) - 1; seg >= 0; --seg) {
    if (posed[static_cast<size_t>(seg)] < core::kMinSegmentStations) continue;
    if (static_cast<int>(candidates.size()) == core::kMaxSegments) break;
    candidates.push_back(seg);
  }
  std::sort(candidates.begin(), candidates.end());
  std::vector<core::Station> out;
  for (size_t k = 0; k < r.keyframes.size(); ++k) {
    const vision::KeyframePose& kp = r.keyframes[k];
    if (!kp.posed || !std::binary_search(candidates.begin(), candidates.end(), kp.segment)) continue;
    core::Station s;
    s.utime = utimes_[k];
    s.T_base_ee = hand_[k];
    s.T_cam_ref = kp.T_cam_world;
    s.segment = kp.segment;
    out.push_back(s);
  }
  // ... the newest max_stations of their stations, and again only segments that keep enough.
  if (static_cast<int>(out.size()) > max_stations_) out.erase(out.begin(), out.end() - max_stations_);
  std::map<int, int> kept;
  for (const core::Station& s : out) ++kept[s.segment];
  out.erase(std::remove_if(out.begin(), out.end(),
                           [&](const core::Station& s) { return kept[s.segment] < core::kMinSegmentStations; }),
            out.end());
  return out;
}

std::vector<core::CameraPoseCovariance> KeyframeReconstruction::Covariances() const {
  const vision::Reconstruction& r = rec_.result();
  std::vector<core::CameraPoseCovariance> out;
  for (const vision::PoseCovariance& p : r.covariances) {
    core::CameraPoseCovariance c;
    for (const int kf : p.keyframes) c.utimes.push_back(utimes_[static_cast<size_t>(kf - r.first_keyframe)]);
    c.covariance = p.covariance;
    c.weights_fit = p.independent_errors;
    out.push_back(std::move(c));
  }
  return out;
}

std::vector<int64_t> KeyframeReconstruction::CoveredUtimes() const {
  const vision::Reconstruction& r = rec_.result();
  std::vector<int64_t> out;
  for (const vision::PoseCovariance& p : r.covariances) {
    for (const int kf : p.keyframes) out.push_back(utimes_[static_cast<size_t>(kf - r.first_keyframe)]);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<int> KeyframeReconstruction::UsedSegments() const {
  std::vector<int> used;
  for (const core::Station& s : Stations()) {
    if (used.empty() || used.back() != s.segment) used.push_back(s.segment);
  }
  return used;
}

std::vector<std::string> KeyframeReconstruction::Notes() const {
  const std::vector<int> posed = PosedPerSegment();
  const std::vector<int> used = UsedSegments();
  std::vector<std::string> notes;
  for (int seg = 0; seg < static_cast<int>(posed.size()); ++seg) {
    if (std::binary_search(used.begin(), used.end(), seg)) continue;
    const int n = posed[static_cast<size_t>(seg)];
    notes.push_back("segment " + std::to_string(seg) + " (" + std::to_string(n) + " keyframes) not used: " +
                    (n < core::kMinSegmentStations
                         ? "fewer than " + std::to_string(core::kMinSegmentStations) + " cannot fit its scale and frame"
                         : "older than the newest " + std::to_string(core::kMaxSegments) + " segments or " +
                               std::to_string(max_stations_) + " stations solved"));
  }
  return notes;
}

}  // namespace handeye::pipeline
