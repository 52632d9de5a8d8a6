#include "log_stations.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/pose_file.h"
#include "handeye/robot/joint_pose_buffer.h"
#include "handeye/vision/image_codec.h"
#include "handeye/vision/point_tracker.h"
#include "handeye/pipeline/keyframe_reconstruction.h"
#include "handeye/pipeline/station_taker.h"

namespace handeye::app {
namespace {

// Problems kept verbatim for the user; the rest are only counted.
constexpr size_t kMaxWarnings = 8;
// Frames of a still period tried, from the middle outwards, before it counts as not found.
constexpr int kDetectionTries = 5;

// A keyframe closer than this (both) to the last one is not taken, station or not.
constexpr double kSamePlaceRotationRad = 0.5 * M_PI / 180.0;
constexpr double kSamePlaceTranslationM = 0.005;

enum class Stillness { kMoving, kStill, kUnknown };

struct StampedImageEvent {
  size_t index = 0;        // in the reader's replay order
  int64_t robot_utime = 0;  // image stamp + time offset
  Stillness stillness = Stillness::kUnknown;
};

// Keeps `text` for the user when there is room.
void Warn(LogStations* out, const std::string& text) {
  if (out->warnings.size() < kMaxWarnings) out->warnings.push_back(text);
}

// The runs [begin, end) of consecutive still images in `judged` (time order): the still periods.
std::vector<std::pair<size_t, size_t>> StillPeriods(const std::vector<StampedImageEvent>& judged) {
  std::vector<std::pair<size_t, size_t>> periods;
  for (size_t begin = 0; begin < judged.size();) {
    if (judged[begin].stillness != Stillness::kStill) {
      ++begin;
      continue;
    }
    size_t end = begin;
    while (end < judged.size() && judged[end].stillness == Stillness::kStill) ++end;
    periods.emplace_back(begin, end);
    begin = end;
  }
  return periods;
}

// The image of the reader's event `index`, decoded to grey (`data` the scratch for its
// bytes). Throws vision::ImageDecodeError naming what is wrong with it.
vision::GrayImage ReadImage(io::LogReader& reader, size_t index, std::vector<uint8_t>* data) {
  reader.ReadData(index, data);
  const io::DecodeResult<vision::EncodedImage> encoded = io::DecodeImage(data->data(), data->size());
  if (!encoded.ok()) throw vision::ImageDecodeError(encoded.message);
  return vision::Decode(encoded.value);
}

// The targetless stations from keyframes (time order, each its points sorted by id, at the
// robot times `utimes`, judged still or moving so that the joints are around them): the
// keyframes reconstructed up to scale, one station per posed keyframe of the segments used
// (pipeline::KeyframeReconstruction), each segment its own scale and frame.
void ReconstructKeyframes(const io::Scenario& config, const std::vector<std::vector<vision::Track>>& keyframes,
                          const std::vector<int64_t>& utimes, const vision::ReconstructionOptions& options,
                          const robot::JointPoseBuffer& buffer, const std::string& log_path, LogStations* out) {
  for (const std::vector<vision::Track>& tracks : keyframes) out->keyframe_tracks.push_back(static_cast<int>(tracks.size()));
  // How many of a keyframe's tracks reach the next one: the tracks that survive a move.
  std::vector<double> survival;
  for (size_t k = 0; k + 1 < keyframes.size(); ++k) {
    if (keyframes[k].empty()) continue;
    size_t shared = 0;
    size_t j = 0;
    for (const vision::Track& t : keyframes[k]) {  // both sorted by id
      while (j < keyframes[k + 1].size() && keyframes[k + 1][j].id < t.id) ++j;
      shared += j < keyframes[k + 1].size() && keyframes[k + 1][j].id == t.id;
    }
    survival.push_back(100.0 * static_cast<double>(shared) / static_cast<double>(keyframes[k].size()));
  }
  if (!survival.empty()) {
    std::nth_element(survival.begin(), survival.begin() + static_cast<long>(survival.size() / 2), survival.end());
    out->median_track_survival_percent = survival[survival.size() / 2];
  }
  pipeline::KeyframeReconstruction rec(config.camera.model, options, std::max(3, static_cast<int>(keyframes.size())));
  for (size_t k = 0; k < keyframes.size(); ++k) {
    // Judged still or moving, so the joints are around it.
    rec.Add({utimes[k], buffer.PoseAt(utimes[k]).T_base_ee, keyframes[k], false});
  }
  rec.Finish();
  const vision::Reconstruction& r = rec.reconstruction();
  out->segments = r.segments;
  out->segment_reasons = r.segment_reasons;
  const std::vector<int> posed = rec.PosedPerSegment();
  const std::vector<int> used = rec.UsedSegments();
  for (int seg = 0; seg < r.segments; ++seg) {
    if (!std::binary_search(used.begin(), used.end(), seg)) out->target_not_found += posed[static_cast<size_t>(seg)];
  }
  for (const std::string& note : rec.Notes()) Warn(out, log_path + ": " + note);
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const vision::KeyframePose& kp = r.keyframes[k];
    if (!kp.posed) {
      ++out->target_not_found;
      Warn(out, log_path + ": keyframe at utime " + std::to_string(utimes[k]) + " not posed: " + kp.message);
    }
  }
  out->stations = rec.Stations();
  out->covariances = rec.Covariances();
}

// The targetless stations from points tracked through every image of `stream` (time order):
// keyframes at the middle image of each run of still images in `judged` and on the moving arm
// between them, then ReconstructKeyframes.
void TrackedStations(io::LogReader& reader, const io::Scenario& config,
                     const std::vector<StampedImageEvent>& stream,
                     const std::vector<StampedImageEvent>& judged,
                     const robot::JointPoseBuffer& buffer, const std::string& log_path,
                     LogStations* out) {
  std::vector<size_t> keyframe_events;  // reader indices of the keyframes, ascending
  for (const auto& [begin, end] : StillPeriods(judged)) {
    ++out->still_periods;
    keyframe_events.push_back(judged[(begin + end) / 2].index);
  }
  // Between stations (and through a routine that never stops, as in the seed's Experiment 2),
  // keyframes on the moving arm too, each time the flange has turned or moved enough since the
  // last keyframe: they carry the structure across the moves.
  {
    // The daemon section's thresholds, as the daemon takes them (a threshold of 0 is off; both
    // off, no keyframes on the moving arm).
    const double moving_rotation_rad = config.daemon.keyframe_rotation_deg > 0.0
                                           ? config.daemon.keyframe_rotation_deg * M_PI / 180.0
                                           : std::numeric_limits<double>::infinity();
    const double moving_translation_m = config.daemon.keyframe_translation_m > 0.0
                                            ? config.daemon.keyframe_translation_m
                                            : std::numeric_limits<double>::infinity();
    std::vector<size_t> all;
    std::optional<Eigen::Isometry3d> last;
    size_t next_still = 0;
    for (const StampedImageEvent& e : judged) {
      const robot::PoseAtResult pose = buffer.PoseAt(e.robot_utime);
      if (pose.status != robot::PoseStatus::kOk) continue;
      const bool station = next_still < keyframe_events.size() && keyframe_events[next_still] == e.index;
      if (station) ++next_still;
      if (last) {
        const Eigen::Isometry3d d = last->inverse() * pose.T_base_ee;
        const double angle = Eigen::AngleAxisd(d.linear()).angle();
        const double moved = d.translation().norm();
        // A station where the last keyframe was adds no view (and two views from one place
        // would let the reconstruction start from a baseline of noise).
        if (angle < kSamePlaceRotationRad && moved < kSamePlaceTranslationM) continue;
        if (!station && angle < moving_rotation_rad && moved < moving_translation_m) continue;
      }
      all.push_back(e.index);
      last = pose.T_base_ee;
    }
    keyframe_events.swap(all);
  }
  vision::PointTracker tracker(pipeline::MakePointTrackerOptions(config));
  std::vector<std::vector<vision::Track>> keyframes;
  std::vector<int64_t> keyframe_utimes;
  std::vector<uint8_t> data;
  size_t next = 0;
  // A keyframe whose image could not be used (corrupt, or held by the tracker) waits for the
  // next usable image with a pose, before the next keyframe, as the daemon takes the next frame.
  bool waiting = false;
  for (const StampedImageEvent& e : stream) {
    const bool keyframe = next < keyframe_events.size() && e.index == keyframe_events[next];
    if (!keyframe && !waiting && next == keyframe_events.size()) break;
    if (keyframe) {
      ++next;
      if (waiting) {
        ++out->target_not_found;
        Warn(out, log_path + ": a keyframe is lost: no usable image with a pose between its own and the next "
                             "keyframe's, at event " + std::to_string(e.index));
      }
      waiting = false;
    }
    vision::GrayImage gray;
    try {
      gray = ReadImage(reader, e.index, &data);
    } catch (const vision::ImageDecodeError& error) {
      // A frame lost in the middle of the stream: the tracker's prediction spans the gap in
      // the stamps.
      ++out->images_corrupt;
      Warn(out, log_path + ": image at event " + std::to_string(e.index) + ": " + error.what() +
                    (keyframe ? " (a keyframe's: the next usable image takes its place)" : ""));
      waiting = waiting || keyframe;
      continue;
    }
    tracker.Process(gray, e.robot_utime);
    if (!keyframe && !(waiting && buffer.PoseAt(e.robot_utime).status == robot::PoseStatus::kOk)) continue;
    if (tracker.last_frame().held) {
      // Most tracks lost at once in this image (garbage that decoded, a flash): it gives none,
      // and an empty keyframe would break the reconstruction into a new segment.
      if (keyframe) {
        Warn(out, log_path + ": keyframe image at event " + std::to_string(e.index) +
                      " not used: it lost most tracks at once (held by the tracker); the next usable image takes its place");
      }
      waiting = true;
      continue;
    }
    keyframes.push_back(tracker.Anchor());
    keyframe_utimes.push_back(e.robot_utime);
    out->keyframes_moved += !keyframe;
    waiting = false;
  }
  if (waiting) {
    ++out->target_not_found;
    Warn(out, log_path + ": the last keyframe is lost: no usable image with a pose after it");
  }
  ReconstructKeyframes(config, keyframes, keyframe_utimes, {}, buffer, log_path, out);
}

// A still period's detection: the target found in one of its images.
struct StillDetection {
  int64_t utime = 0;  // robot clock
  Eigen::Isometry3d T_base_ee = Eigen::Isometry3d::Identity();
  pipeline::FrontEndObservation observation;
};

// Pass 3: one detection per run of consecutive still images in `images` (judged, time order),
// in the middle one or, failing that, the next ones outwards; the periods without one are
// counted and named in `out`.
std::vector<StillDetection> DetectInStillPeriods(io::LogReader& reader, const std::vector<StampedImageEvent>& images,
                                                 pipeline::FrontEnd& front_end, const robot::JointPoseBuffer& buffer,
                                                 const std::string& log_path, LogStations* out) {
  std::vector<StillDetection> detections;
  std::vector<uint8_t> data;
  for (const auto& [begin, end] : StillPeriods(images)) {
    ++out->still_periods;
    const size_t middle = (begin + end) / 2;
    bool found = false;
    std::string why;
    for (int k = 0; k < kDetectionTries && !found; ++k) {
      // middle, middle + 1, middle - 1, middle + 2, ...
      const long offset = (k + 1) / 2 * (k % 2 == 1 ? 1 : -1);
      const long j = static_cast<long>(middle) + offset;
      if (j < static_cast<long>(begin) || j >= static_cast<long>(end)) continue;
      const StampedImageEvent& e = images[static_cast<size_t>(j)];
      vision::GrayImage gray;
      try {  // its message decoded in pass 1, its pixels are decoded here
        gray = ReadImage(reader, e.index, &data);
      } catch (const vision::ImageDecodeError& error) {
        ++out->images_corrupt;
        why = error.what();
        continue;
      }
      pipeline::FrontEndObservation obs = front_end.Observe(gray);
      if (!obs.found) {
        why = obs.message;
        continue;
      }
      const robot::PoseAtResult pose = buffer.PoseAt(e.robot_utime);
      if (pose.status != robot::PoseStatus::kOk) {  // judged still, so joints are around it
        why = robot::ToString(pose.status);
        continue;
      }
      detections.push_back({e.robot_utime, pose.T_base_ee, std::move(obs)});
      found = true;
    }
    if (!found) {
      ++out->target_not_found;
      Warn(out, log_path + ": still period at utime " + std::to_string(images[middle].robot_utime) +
                    ": target not found (" + why + ")");
    }
  }
  return detections;
}

}  // namespace

LogStations StationsFromLog(const std::string& log_path, const io::Scenario& config,
                            const LogStationOptions& options) {
  options.Validate();
  // The daemon's front end for the configuration's target (gate included).
  std::unique_ptr<pipeline::FrontEnd> front_end;
  try {
    if (!options.targetless || options.points == LogStationOptions::Points::kTargetCorners) {
      front_end = pipeline::MakeTargetFrontEnd(config);
    }
  } catch (const std::invalid_argument& e) {
    std::string why = e.what();
    const std::string prefix = config.path + ": ";
    if (why.rfind(prefix, 0) == 0) why.erase(0, prefix.size());
    throw io::InputError({{config.path, 0, why}});
  }
  const robot::SerialChain chain = io::BuildChain(config.robot);
  io::LogReader reader(log_path);
  LogStations out;
  out.log_defects = static_cast<int64_t>(reader.defects().size());
  auto warn = [&out](const std::string& text) { Warn(&out, text); };
  for (const io::LogDefect& d : reader.defects()) warn(d.message);  // names the log already
  if (front_end && config.scene.chessboards.size() > 1) {
    warn(config.path + ": several chessboards; the first defines the target frame");
  }

  // Pass 1: every joint state, so that any image stamp can be interpolated.
  int64_t joint_events = 0;
  for (size_t i = 0; i < reader.size(); ++i) {
    joint_events += reader.Info(i).channel == config.joint_states.channel;
  }
  robot::JointPoseBuffer::Options bo;
  bo.capacity = static_cast<int>(std::max<int64_t>(2, joint_events));
  bo.max_gap_us = options.max_gap_us;
  bo.Validate();
  robot::JointPoseBuffer buffer(chain, bo);
  std::vector<uint8_t> data;
  std::vector<StampedImageEvent> images;
  for (size_t i = 0; i < reader.size(); ++i) {
    const io::LogEventInfo& info = reader.Info(i);
    const bool is_joint = info.channel == config.joint_states.channel;
    const bool is_image = info.channel == config.camera.channel;
    if (!is_joint && !is_image) continue;
    reader.ReadData(i, &data);
    if (is_joint) {
      const io::DecodeResult<robot::JointState> js = io::DecodeJointState(data.data(), data.size());
      if (!js.ok()) {
        ++out.undecodable;
        warn(log_path + ": joint state at byte " + std::to_string(info.offset) + ": " + js.message);
        continue;
      }
      if (buffer.Add(js.value) != robot::JointRejection::kNone) {
        ++out.joint_states_rejected;
        warn(log_path + ": joint state at byte " + std::to_string(info.offset) + ": " +
             buffer.LastRejectionMessage());
      } else {
        ++out.joint_states;
      }
      continue;
    }
    const io::DecodeResult<vision::EncodedImage> image = io::DecodeImage(data.data(), data.size());
    if (!image.ok()) {
      ++out.undecodable;
      warn(log_path + ": image at byte " + std::to_string(info.offset) + ": " + image.message);
      continue;
    }
    const int64_t robot_utime = image.value.utime + options.time_offset_us;
    // A stamp far ahead of the log's clock (a corrupted or misconfigured clock) would make every
    // true image after it look like time going backwards: refused first, as the daemon does.
    const int64_t ahead_us = robot_utime - info.utime;
    if (static_cast<double>(ahead_us) > config.daemon.max_stamp_ahead_s * 1e6) {
      ++out.images_out_of_order;
      warn(log_path + ": image at byte " + std::to_string(info.offset) + ": stamp " +
           std::to_string(image.value.utime) + " us is " + std::to_string(ahead_us / 1000) +
           " ms ahead of the log's clock (at most daemon.max_stamp_ahead_s); skipped");
      continue;
    }
    if (!images.empty() && robot_utime <= images.back().robot_utime) {
      // Time going backwards (a camera clock reset, a log merged from two): the still periods
      // and the tracking need the images in time order, as the daemon takes them.
      ++out.images_out_of_order;
      warn(log_path + ": image at byte " + std::to_string(info.offset) + ": stamp " +
           std::to_string(image.value.utime) + " us is not after the previous image's; skipped");
      continue;
    }
    ++out.images;
    images.push_back({i, robot_utime, Stillness::kUnknown});
  }

  // Pass 2: stillness of every image, from the joints around it.
  Eigen::VectorXd q_at, q_near;
  for (StampedImageEvent& e : images) {
    const int64_t t = e.robot_utime;
    if (buffer.JointsAt(t, &q_at) != robot::PoseStatus::kOk) continue;
    e.stillness = Stillness::kStill;
    for (const int64_t dt : {-options.still_window_us, -options.still_window_us / 2,
                             options.still_window_us / 2, options.still_window_us}) {
      if (buffer.JointsAt(t + dt, &q_near) != robot::PoseStatus::kOk) {
        e.stillness = Stillness::kUnknown;
        break;
      }
      if ((q_near - q_at).cwiseAbs().maxCoeff() > options.still_tolerance_rad) {
        e.stillness = Stillness::kMoving;
      }
    }
    out.still_images += e.stillness == Stillness::kStill;
    out.unknown_stillness += e.stillness == Stillness::kUnknown;
  }
  // Every image, for the tracking of the targetless mode.
  const std::vector<StampedImageEvent> stream = images;
  // Unknown images are set aside: they neither extend nor end a still period.
  std::vector<StampedImageEvent> judged;
  for (const StampedImageEvent& e : images) {
    if (e.stillness != Stillness::kUnknown) judged.push_back(e);
  }
  images.swap(judged);

  if (options.targetless && options.points == LogStationOptions::Points::kTracked) {
    TrackedStations(reader, config, stream, images, buffer, log_path, &out);
    return out;
  }

  const std::vector<StillDetection> detections = DetectInStillPeriods(reader, images, *front_end, buffer, log_path, &out);
  if (options.targetless) {  // the target's corners without its model
    std::vector<std::vector<vision::Track>> keyframes;
    std::vector<int64_t> utimes;
    for (const StillDetection& d : detections) {
      std::vector<vision::Track> corners;
      corners.reserve(d.observation.image_points.size());
      for (size_t k = 0; k < d.observation.image_points.size(); ++k) {
        corners.push_back({static_cast<int64_t>(k), d.observation.image_points[k]});
      }
      keyframes.push_back(std::move(corners));
      utimes.push_back(d.utime);
    }
    // Detected afresh in each image: their errors do not drift from keyframe to keyframe. And
    // matched by index, without outliers: a small target (an AprilTag board of 4 tags has 16
    // corners) may start and pose the reconstruction with all its corners, down to the
    // reconstruction's floors.
    vision::ReconstructionOptions ro;
    ro.independent_errors = true;
    int corners = std::numeric_limits<int>::max();
    for (const std::vector<vision::Track>& k : keyframes) corners = std::min(corners, static_cast<int>(k.size()));
    if (!keyframes.empty()) {
      ro.min_init_points = std::clamp(corners, 8, ro.min_init_points);
      ro.min_pose_inliers = std::clamp(corners, 6, ro.min_pose_inliers);
    }
    ReconstructKeyframes(config, keyframes, utimes, ro, buffer, log_path, &out);
    return out;
  }
  for (const StillDetection& d : detections) {
    core::Station station;
    station.utime = d.utime;
    station.T_base_ee = d.T_base_ee;
    station.T_cam_ref = d.observation.T_cam_ref;
    station.camera_covariance = d.observation.camera_covariance;
    out.stations.push_back(station);
  }
  return out;
}

}  // namespace handeye::app
