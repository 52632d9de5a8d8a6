#include "handeye/io/lcm_messages.h"

#include <cstring>
#include <limits>
#include <new>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>

#include "bot_core/image_t.hpp"
#include "bot_core/joint_state_t.hpp"
#include "handeye/core/error.h"

namespace handeye::io {
namespace {

// Walks the big-endian LCM wire format with a bound check on every read, before the generated
// decoder runs: the generated code resizes vectors to whatever a length field says (a garbage
// int32 size allocates gigabytes, a zero string length reads past the buffer), so it may only
// see buffers whose every length has been checked here.
class WireScanner {
 public:
  WireScanner(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  bool ReadI16(const char* what, int16_t* value) { return ReadInt(what, 2, value); }
  bool ReadI32(const char* what, int32_t* value) { return ReadInt(what, 4, value); }
  bool ReadI64(const char* what, int64_t* value) { return ReadInt(what, 8, value); }

  // A count or byte length: must be >= 0 and, times `element_bytes`, fit in what is left.
  bool CheckLength(const char* what, int64_t count, size_t element_bytes) {
    if (count < 0) return Fail(std::string(what) + " is negative (" + std::to_string(count) + ")");
    if (static_cast<uint64_t>(count) > Remaining() / element_bytes) {
      return Fail(std::string(what) + " = " + std::to_string(count) + " needs " +
                  std::to_string(static_cast<uint64_t>(count) * element_bytes) +
                  " bytes, only " + std::to_string(Remaining()) + " left");
    }
    return true;
  }
  bool Skip(const char* what, int64_t count, size_t element_bytes) {
    if (!CheckLength(what, count, element_bytes)) return false;
    pos_ += static_cast<size_t>(count) * element_bytes;
    return true;
  }
  // An LCM string: int32 length including the terminating NUL, then the bytes.
  bool SkipString(const char* what) {
    const size_t start = pos_;
    int32_t length = 0;
    if (!ReadI32(what, &length)) return false;
    if (length < 1) {
      pos_ = start;
      return Fail(std::string(what) + " has length " + std::to_string(length) +
                  " (at least 1 for the NUL)");
    }
    if (!CheckLength(what, length, 1)) return false;
    if (data_[pos_ + static_cast<size_t>(length) - 1] != 0 ||
        std::memchr(data_ + pos_, 0, static_cast<size_t>(length) - 1) != nullptr) {
      return Fail(std::string(what) + " is not a NUL-terminated string");
    }
    pos_ += static_cast<size_t>(length);
    return true;
  }
  bool ExpectEnd() {
    if (pos_ == size_) return true;
    return Fail(std::to_string(size_ - pos_) + " trailing bytes after the message");
  }

  size_t Remaining() const { return size_ - pos_; }
  const std::string& error() const { return error_; }

 private:
  template <typename T>
  bool ReadInt(const char* what, size_t bytes, T* value) {
    if (Remaining() < bytes) {
      return Fail(std::string("truncated: ") + what + " needs " + std::to_string(bytes) +
                  " bytes, only " + std::to_string(Remaining()) + " left");
    }
    uint64_t v = 0;
    for (size_t i = 0; i < bytes; ++i) v = (v << 8) | data_[pos_ + i];
    // Two's complement reinterpretation of the low `bytes` bytes.
    if (bytes < 8 && (v >> (8 * bytes - 1)) != 0) v |= ~uint64_t{0} << (8 * bytes);
    *value = static_cast<T>(static_cast<int64_t>(v));
    pos_ += bytes;
    return true;
  }
  bool Fail(const std::string& message) {
    error_ = message + " (byte " + std::to_string(pos_) + " of " + std::to_string(size_) + ")";
    return false;
  }

  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
  std::string error_;
};

template <typename T>
DecodeResult<T> Failure(DecodeStatus status, std::string message) {
  DecodeResult<T> result;
  result.status = status;
  result.message = std::move(message);
  return result;
}

std::string Hex(uint64_t value) {
  static const char kDigits[] = "0123456789abcdef";
  std::string text = "0x";
  for (int shift = 60; shift >= 0; shift -= 4) text += kDigits[(value >> shift) & 0xf];
  return text;
}

// Checks the wire layout of bot_core joint_state_t (fields in .lcm order).
bool ScanJointState(WireScanner* s) {
  int64_t utime = 0;
  int16_t num_joints = 0;
  if (!s->ReadI64("utime", &utime) || !s->ReadI16("num_joints", &num_joints)) return false;
  if (!s->CheckLength("num_joints", num_joints, 1)) return false;
  for (int i = 0; i < num_joints; ++i) {
    if (!s->SkipString("joint_name")) return false;
  }
  return s->Skip("joint_position", num_joints, 4) && s->Skip("joint_velocity", num_joints, 4) &&
         s->Skip("joint_effort", num_joints, 4) && s->ExpectEnd();
}

// Checks the wire layout of bot_core image_t (fields in .lcm order).
bool ScanImage(WireScanner* s) {
  int64_t utime = 0;
  int32_t header[5] = {};
  const char* names[5] = {"width", "height", "row_stride", "pixelformat", "size"};
  if (!s->ReadI64("utime", &utime)) return false;
  for (int i = 0; i < 5; ++i) {
    if (!s->ReadI32(names[i], &header[i])) return false;
  }
  int32_t nmetadata = 0;
  if (!s->Skip("size", header[4], 1) || !s->ReadI32("nmetadata", &nmetadata)) return false;
  // Each entry takes at least 9 bytes (string length, NUL, n): bounds the count first.
  if (!s->CheckLength("nmetadata", nmetadata, 9)) return false;
  for (int i = 0; i < nmetadata; ++i) {
    int32_t n = 0;
    if (!s->SkipString("metadata key") || !s->ReadI32("metadata n", &n) ||
        !s->Skip("metadata value", n, 1)) {
      return false;
    }
  }
  return s->ExpectEnd();
}

// Runs the scanner then the generated decoder, whose return value must match the size.
template <typename Lcm, typename Scan>
bool DecodeWire(const uint8_t* data, size_t size, Scan scan, Lcm* message, std::string* error) {
  if (size > static_cast<size_t>(std::numeric_limits<int>::max())) {
    *error = "message of " + std::to_string(size) + " bytes exceeds the LCM limit";
    return false;
  }
  WireScanner scanner(data, size);
  int64_t hash = 0;
  if (!scanner.ReadI64("fingerprint", &hash)) {
    *error = scanner.error();
    return false;
  }
  if (static_cast<uint64_t>(hash) != static_cast<uint64_t>(Lcm::getHash())) {
    *error = "fingerprint " + Hex(static_cast<uint64_t>(hash)) + " is not " +
             Lcm::getTypeName() + "'s " + Hex(static_cast<uint64_t>(Lcm::getHash()));
    return false;
  }
  if (!scan(&scanner)) {
    *error = scanner.error();
    return false;
  }
  try {
    const int used = message->decode(data, 0, static_cast<int>(size));
    if (used != static_cast<int>(size)) {
      *error = std::string(Lcm::getTypeName()) + " decoder consumed " + std::to_string(used) +
               " of " + std::to_string(size) + " bytes";
      return false;
    }
  } catch (const std::bad_alloc&) {
    *error = "out of memory decoding " + std::to_string(size) + " bytes";
    return false;
  }
  return true;
}

// The generated encoder into a buffer of exactly the encoded size.
template <typename Lcm>
std::vector<uint8_t> EncodeLcm(const Lcm& msg) {
  std::vector<uint8_t> bytes(static_cast<size_t>(msg.getEncodedSize()));
  const int written = msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  // The buffer has the size the type itself computed: a mismatch is a bug in LCM.
  HANDEYE_CHECK(written == static_cast<int>(bytes.size()),
                std::string(Lcm::getTypeName()) + " encoder wrote " + std::to_string(written) +
                    " of " + std::to_string(bytes.size()) + " bytes");
  return bytes;
}

std::string Join(const std::vector<std::string>& problems) {
  std::string text;
  for (const std::string& p : problems) text += (text.empty() ? "" : "; ") + p;
  return text;
}

bool KnownFormat(int32_t code) {
  switch (static_cast<vision::PixelFormat>(code)) {
    case vision::PixelFormat::kGray:
    case vision::PixelFormat::kRgb:
    case vision::PixelFormat::kBgr:
    case vision::PixelFormat::kMjpeg:
      return true;
  }
  return false;
}

}  // namespace

int BytesPerPixel(vision::PixelFormat format) {
  switch (format) {
    case vision::PixelFormat::kGray:
      return 1;
    case vision::PixelFormat::kRgb:
    case vision::PixelFormat::kBgr:
      return 3;
    case vision::PixelFormat::kMjpeg:
      return 0;
  }
  return 0;
}

std::vector<uint8_t> EncodeJointState(const robot::JointState& state) {
  const size_t n = state.names.size();
  std::vector<std::string> problems;
  if (n > static_cast<size_t>(std::numeric_limits<int16_t>::max())) {
    problems.push_back(std::to_string(n) + " joints exceed the int16 num_joints");
  }
  if (state.positions.size() != n) {
    problems.push_back("positions has " + std::to_string(state.positions.size()) +
                       " entries for " + std::to_string(n) + " names");
  }
  if (!state.velocities.empty() && state.velocities.size() != n) {
    problems.push_back("velocities has " + std::to_string(state.velocities.size()) +
                       " entries for " + std::to_string(n) + " names");
  }
  if (!state.efforts.empty() && state.efforts.size() != n) {
    problems.push_back("efforts has " + std::to_string(state.efforts.size()) + " entries for " +
                       std::to_string(n) + " names");
  }
  for (size_t i = 0; i < n; ++i) {
    if (state.names[i].find('\0') != std::string::npos) {
      problems.push_back("names[" + std::to_string(i) + "] holds a NUL byte");
    }
  }
  if (!problems.empty()) throw std::invalid_argument("EncodeJointState: " + Join(problems));

  bot_core::joint_state_t msg;
  msg.utime = state.utime;
  msg.num_joints = static_cast<int16_t>(n);
  msg.joint_name = state.names;
  msg.joint_position.assign(n, 0.0f);
  msg.joint_velocity.assign(n, 0.0f);
  msg.joint_effort.assign(n, 0.0f);
  for (size_t i = 0; i < n; ++i) {
    msg.joint_position[i] = static_cast<float>(state.positions[i]);
    if (!state.velocities.empty()) msg.joint_velocity[i] = static_cast<float>(state.velocities[i]);
    if (!state.efforts.empty()) msg.joint_effort[i] = static_cast<float>(state.efforts[i]);
  }
  return EncodeLcm(msg);
}

struct JointStateDecoder::Wire {
  bot_core::joint_state_t msg;
};

JointStateDecoder::JointStateDecoder() : wire_(std::make_unique<Wire>()) {}
JointStateDecoder::~JointStateDecoder() = default;

DecodeStatus JointStateDecoder::Decode(const uint8_t* data, size_t size) {
  message_.clear();
  std::string error;
  if (!DecodeWire(data, size, ScanJointState, &wire_->msg, &error)) {
    message_ = "joint_state_t: " + error;
    return DecodeStatus::kMalformed;
  }
  const bot_core::joint_state_t& msg = wire_->msg;
  value_.utime = msg.utime;
  value_.names.resize(msg.joint_name.size());
  for (size_t i = 0; i < msg.joint_name.size(); ++i) value_.names[i].assign(msg.joint_name[i]);
  value_.positions.assign(msg.joint_position.begin(), msg.joint_position.end());
  value_.velocities.assign(msg.joint_velocity.begin(), msg.joint_velocity.end());
  value_.efforts.assign(msg.joint_effort.begin(), msg.joint_effort.end());
  return DecodeStatus::kOk;
}

DecodeResult<robot::JointState> DecodeJointState(const uint8_t* data, size_t size) {
  JointStateDecoder decoder;
  if (decoder.Decode(data, size) != DecodeStatus::kOk) {
    return Failure<robot::JointState>(DecodeStatus::kMalformed, decoder.message());
  }
  DecodeResult<robot::JointState> result;
  result.status = DecodeStatus::kOk;
  result.value = decoder.value();
  return result;
}

std::string ImageProblem(const vision::EncodedImage& image) {
  std::vector<std::string> problems;
  if (image.width <= 0) problems.push_back("width " + std::to_string(image.width) + " <= 0");
  if (image.height <= 0) problems.push_back("height " + std::to_string(image.height) + " <= 0");
  if (image.data.empty()) problems.push_back("no data");
  if (image.data.size() > static_cast<size_t>(std::numeric_limits<int32_t>::max())) {
    problems.push_back("data of " + std::to_string(image.data.size()) + " bytes exceeds int32");
  }
  if (!KnownFormat(static_cast<int32_t>(image.format))) {
    problems.push_back("unknown pixel format " +
                       std::to_string(static_cast<int32_t>(image.format)));
  } else if (const int channels = BytesPerPixel(image.format); channels > 0) {
    const int64_t min_stride = int64_t{image.width} * channels;
    if (image.row_stride < min_stride) {
      problems.push_back("row_stride " + std::to_string(image.row_stride) + " < width * " +
                         std::to_string(channels) + " = " + std::to_string(min_stride));
    } else if (image.height > 0 &&
               int64_t{image.row_stride} * image.height != static_cast<int64_t>(image.data.size())) {
      // Exactly the rows, as vision::Decode requires: extra bytes would be data of unknown
      // meaning.
      problems.push_back("row_stride * height = " +
                         std::to_string(int64_t{image.row_stride} * image.height) + " != size " +
                         std::to_string(image.data.size()));
    }
  } else if (image.row_stride < 0) {
    problems.push_back("row_stride " + std::to_string(image.row_stride) + " < 0");
  }
  return Join(problems);
}

std::vector<uint8_t> EncodeImage(const vision::EncodedImage& image) {
  const std::string problem = ImageProblem(image);
  if (!problem.empty()) throw std::invalid_argument("EncodeImage: " + problem);
  bot_core::image_t msg;
  msg.utime = image.utime;
  msg.width = image.width;
  msg.height = image.height;
  msg.row_stride = image.row_stride;
  msg.pixelformat = static_cast<int32_t>(image.format);
  msg.size = static_cast<int32_t>(image.data.size());
  msg.data = image.data;
  msg.nmetadata = 0;
  return EncodeLcm(msg);
}

DecodeResult<vision::EncodedImage> DecodeImage(const uint8_t* data, size_t size) {
  bot_core::image_t msg;
  std::string error;
  if (!DecodeWire(data, size, ScanImage, &msg, &error)) {
    return Failure<vision::EncodedImage>(DecodeStatus::kMalformed, "image_t: " + error);
  }
  DecodeResult<vision::EncodedImage> result;
  result.value.utime = msg.utime;
  result.value.width = msg.width;
  result.value.height = msg.height;
  result.value.row_stride = msg.row_stride;
  result.value.format = static_cast<vision::PixelFormat>(msg.pixelformat);
  result.value.data = std::move(msg.data);

  std::vector<std::string> problems;
  if (const std::string p = ImageProblem(result.value); !p.empty()) problems.push_back(p);
  std::set<std::string> keys;
  for (size_t i = 0; i < msg.metadata.size(); ++i) {
    const std::string& key = msg.metadata[i].key;
    if (key.empty()) problems.push_back("metadata[" + std::to_string(i) + "] has an empty key");
    else if (!keys.insert(key).second) problems.push_back("metadata key '" + key + "' repeated");
  }
  if (!problems.empty()) {
    return Failure<vision::EncodedImage>(DecodeStatus::kInvalid, "image_t: " + Join(problems));
  }
  result.status = DecodeStatus::kOk;
  return result;
}

}  // namespace handeye::io
