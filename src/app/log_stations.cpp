#include "log_stations.h"

#include <cmath>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "handeye/io/lcm_log.h"
#include "handeye/io/lcm_messages.h"
#include "handeye/io/pose_file.h"
#include "handeye/robot/joint_pose_buffer.h"
#include "handeye/vision/image_codec.h"
#include "handeye/pipeline/station_taker.h"

namespace handeye::app {
namespace {

// Problems kept verbatim for the user; the rest are only counted.
constexpr size_t kMaxWarnings = 8;
// Frames of a still period tried, from the middle outwards, before it counts as not found.
constexpr int kDetectionTries = 5;

enum class Stillness { kMoving, kStill, kUnknown };

struct StampedImageEvent {
  size_t index = 0;        // in the reader's replay order
  int64_t robot_utime = 0;  // image stamp + time offset
  Stillness stillness = Stillness::kUnknown;
};

}  // namespace

LogStations StationsFromLog(const std::string& log_path, const io::Scenario& config,
                            const LogStationOptions& options) {
  options.Validate();
  // The daemon's front end for the configuration's target (gate included).
  std::unique_ptr<pipeline::FrontEnd> front_end;
  try {
    front_end = pipeline::MakeTargetFrontEnd(config);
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
  auto warn = [&](const std::string& text) {
    if (out.warnings.size() < kMaxWarnings) out.warnings.push_back(text);
  };
  for (const io::LogDefect& d : reader.defects()) warn(log_path + ": " + d.message);
  if (config.scene.chessboards.size() > 1) {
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
    ++out.images;
    images.push_back({i, image.value.utime + options.time_offset_us, Stillness::kUnknown});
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
  // Unknown images are set aside: they neither extend nor end a still period.
  std::vector<StampedImageEvent> judged;
  for (const StampedImageEvent& e : images) {
    if (e.stillness != Stillness::kUnknown) judged.push_back(e);
  }
  images.swap(judged);

  // Pass 3: one station per run of consecutive still images, detected in the middle one.
  for (size_t begin = 0; begin < images.size();) {
    if (images[begin].stillness != Stillness::kStill) {
      ++begin;
      continue;
    }
    size_t end = begin;
    while (end < images.size() && images[end].stillness == Stillness::kStill) ++end;
    ++out.still_periods;
    const size_t middle = (begin + end) / 2;
    bool found = false;
    std::string why;
    for (int k = 0; k < kDetectionTries && !found; ++k) {
      // middle, middle + 1, middle - 1, middle + 2, ...
      const long offset = (k + 1) / 2 * (k % 2 == 1 ? 1 : -1);
      const long j = static_cast<long>(middle) + offset;
      if (j < static_cast<long>(begin) || j >= static_cast<long>(end)) continue;
      const StampedImageEvent& e = images[static_cast<size_t>(j)];
      reader.ReadData(e.index, &data);
      const io::DecodeResult<vision::EncodedImage> encoded = io::DecodeImage(data.data(), data.size());
      if (!encoded.ok()) {  // decoded in pass 1: only a file changing under us gets here
        why = encoded.message;
        continue;
      }
      vision::GrayImage gray;
      try {
        gray = vision::Decode(encoded.value);
      } catch (const vision::ImageDecodeError& error) {
        why = error.what();
        continue;
      }
      const pipeline::FrontEndObservation obs = front_end->Observe(gray);
      if (!obs.found) {
        why = obs.message;
        continue;
      }
      const robot::PoseAtResult pose = buffer.PoseAt(e.robot_utime);
      if (pose.status != robot::PoseStatus::kOk) {  // judged still, so joints are around it
        why = robot::ToString(pose.status);
        continue;
      }
      core::Station station;
      station.utime = e.robot_utime;
      station.T_base_ee = pose.T_base_ee;
      station.T_cam_ref = obs.T_cam_ref;
      station.camera_covariance = obs.camera_covariance;
      out.stations.push_back(station);
      found = true;
    }
    if (!found) {
      ++out.target_not_found;
      warn(log_path + ": still period at utime " + std::to_string(images[middle].robot_utime) +
           ": target not found (" + why + ")");
    }
    begin = end;
  }
  return out;
}

}  // namespace handeye::app
