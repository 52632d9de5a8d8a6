#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "handeye/robot/joint_state.h"
#include "handeye/vision/image.h"

namespace handeye::io {

/// Outcome of decoding one LCM message.
enum class DecodeStatus {
  kOk,
  kMalformed,  ///< the bytes are not a well-formed message of the type (wrong fingerprint,
               ///< truncated, a length field that points past the end, trailing bytes)
  kInvalid,    ///< well-formed on the wire, but the content is unusable (see the decoder)
};

/// A decoded message or why there is none; decoders never throw.
template <typename T>
struct DecodeResult {
  DecodeStatus status = DecodeStatus::kMalformed;
  std::string message;  ///< empty when ok(); otherwise what is wrong and at which byte offset
  T value{};            ///< meaningful only when ok()
  bool ok() const { return status == DecodeStatus::kOk; }
};

/// Encodes `state` as bot_core joint_state_t (fingerprint included). Positions, velocities
/// and efforts are narrowed to float as the type demands; empty velocities or efforts are
/// sent as zeros (the type has no way to say "none").
/// Throws std::invalid_argument naming the field when the arrays disagree in length, there are
/// more than 32767 joints, or a name holds a NUL byte.
std::vector<uint8_t> EncodeJointState(const robot::JointState& state);

/// Decodes bot_core joint_state_t. Checks the wire only: fingerprint, num_joints >= 0, every
/// length inside the buffer, NUL-terminated names, no trailing bytes. Content is passed on as
/// decoded (NaN positions, duplicate names are for the kinematics to reject); velocities and
/// efforts always have one entry per joint.
DecodeResult<robot::JointState> DecodeJointState(const uint8_t* data, size_t size);

/// DecodeJointState with storage kept from one message to the next, for a stream of joint
/// states: LCM's decoder resizes its vectors and assigns its strings in place, and the result
/// is copied into vectors that keep their capacity, so once a message of the stream's size has
/// been decoded nothing more is allocated (a failure's message is a new string). Same checks.
class JointStateDecoder {
 public:
  JointStateDecoder();
  ~JointStateDecoder();
  JointStateDecoder(const JointStateDecoder&) = delete;
  JointStateDecoder& operator=(const JointStateDecoder&) = delete;
  /// kOk, or kMalformed with message() saying why; value() is valid after kOk until the next
  /// call.
  DecodeStatus Decode(const uint8_t* data, size_t size);
  const robot::JointState& value() const { return value_; }
  const std::string& message() const { return message_; }

 private:
  struct Wire;  // the generated bot_core type, kept inside io
  std::unique_ptr<Wire> wire_;
  robot::JointState value_;
  std::string message_;
};

/// Why `image` cannot travel as an image_t, or "" when it can: width and height > 0, data
/// non-empty, raw formats with row_stride >= width * channels and row_stride * height == size.
std::string ImageProblem(const vision::EncodedImage& image);

/// Encodes `image` as bot_core image_t without metadata. Throws std::invalid_argument with
/// ImageProblem() when the image is not valid.
std::vector<uint8_t> EncodeImage(const vision::EncodedImage& image);

/// Decodes bot_core image_t: the wire checks of DecodeJointState, then kInvalid unless the
/// pixel format is GRAY, RGB, BGR or MJPEG, ImageProblem() is empty, and the metadata keys are
/// non-empty and unique. Metadata is checked, then dropped.
DecodeResult<vision::EncodedImage> DecodeImage(const uint8_t* data, size_t size);

/// Bytes per pixel of a raw format (1 grey, 3 RGB/BGR); 0 for compressed formats.
int BytesPerPixel(vision::PixelFormat format);

}  // namespace handeye::io
