#include "handeye/io/lcm_messages.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "bot_core/image_metadata_t.hpp"
#include "bot_core/image_t.hpp"
#include "bot_core/joint_state_t.hpp"
#include "handeye/command_t.hpp"
#include "handeye/conditioning_t.hpp"
#include "handeye/core/synthetic.h"
#include "handeye/estimate_t.hpp"
#include "handeye/status_t.hpp"

namespace handeye::io {
namespace {

using Catch::Matchers::Contains;

// Positions travel as float: a double in [-4, 4] rad comes back within half a float ulp at 4,
// 2^-22 ~ 2.4e-7 rad.
constexpr double kFloatRoundTripTol = 2.4e-7;

std::vector<uint8_t> Bytes(const std::string& hex) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<uint8_t>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}

std::string Hex(const std::vector<uint8_t>& bytes) {
  static const char kDigits[] = "0123456789abcdef";
  std::string text;
  for (uint8_t b : bytes) {
    text += kDigits[b >> 4];
    text += kDigits[b & 0xf];
  }
  return text;
}

template <typename Lcm>
std::vector<uint8_t> EncodeLcm(const Lcm& message) {
  std::vector<uint8_t> bytes(static_cast<size_t>(message.getEncodedSize()));
  REQUIRE(message.encode(bytes.data(), 0, static_cast<int>(bytes.size())) ==
          static_cast<int>(bytes.size()));
  return bytes;
}

template <typename Lcm>
Lcm DecodeLcm(const std::vector<uint8_t>& bytes) {
  Lcm message;
  REQUIRE(message.decode(bytes.data(), 0, static_cast<int>(bytes.size())) ==
          static_cast<int>(bytes.size()));
  return message;
}

// The fixture that test/io/lcm_python_encode.py builds too (keep the two in step).
robot::JointState FixtureJointState() {
  robot::JointState state;
  state.utime = 1700000000123456;
  state.names = {"shoulder_pan", "elbow", "wrist_3"};
  state.positions = {0.1, -1.5, 3.0};
  state.velocities = {0.25, 0.0, -0.5};
  state.efforts = {1.5, -2.25, 1e-3};
  return state;
}

vision::EncodedImage FixtureImage() {
  vision::EncodedImage image;
  image.utime = 42;
  image.width = 3;
  image.height = 2;
  image.row_stride = 4;
  image.format = vision::PixelFormat::kGray;
  image.data = {0, 1, 2, 3, 250, 251, 252, 253};
  return image;
}

vision::EncodedImage RgbImage(uint64_t* state) {
  vision::EncodedImage image;
  image.utime = 1000 + static_cast<int64_t>(core::Uniform01(state) * 1e6);
  image.width = 5;
  image.height = 4;
  image.row_stride = 16;  // 15 bytes of pixels plus one of padding
  image.format = vision::PixelFormat::kRgb;
  image.data.resize(static_cast<size_t>(image.row_stride * image.height));
  for (uint8_t& b : image.data) b = static_cast<uint8_t>(core::Uniform01(state) * 256.0);
  return image;
}

TEST_CASE("input types keep the bot_core fingerprints", "[lcm]") {
  // What getHash() returns for the bot_core layouts: a changed field, name, type or order
  // changes these, and existing drivers and logs would no longer decode.
  CHECK(static_cast<uint64_t>(bot_core::joint_state_t::getHash()) == 0x3e377b4cebc593a4ull);
  CHECK(static_cast<uint64_t>(bot_core::image_t::getHash()) == 0x14739ffe13d5f5f0ull);
  CHECK(static_cast<uint64_t>(bot_core::image_metadata_t::getHash()) == 0x9a4b634d0577fb8eull);
  CHECK(std::string(bot_core::joint_state_t::getTypeName()) == "joint_state_t");
}

TEST_CASE("pixel format constants agree with vision::PixelFormat", "[lcm]") {
  CHECK(bot_core::image_t::PIXEL_FORMAT_GRAY == static_cast<int32_t>(vision::PixelFormat::kGray));
  CHECK(bot_core::image_t::PIXEL_FORMAT_RGB == static_cast<int32_t>(vision::PixelFormat::kRgb));
  CHECK(bot_core::image_t::PIXEL_FORMAT_BGR == static_cast<int32_t>(vision::PixelFormat::kBgr));
  CHECK(bot_core::image_t::PIXEL_FORMAT_MJPEG ==
        static_cast<int32_t>(vision::PixelFormat::kMjpeg));
}

TEST_CASE("joint state round trip", "[lcm]") {
  const robot::JointState in = FixtureJointState();
  const std::vector<uint8_t> bytes = EncodeJointState(in);
  const DecodeResult<robot::JointState> out = DecodeJointState(bytes.data(), bytes.size());
  REQUIRE(out.ok());
  CHECK(out.message.empty());
  CHECK(out.value.utime == in.utime);
  CHECK(out.value.names == in.names);
  REQUIRE(out.value.positions.size() == 3);
  REQUIRE(out.value.velocities.size() == 3);
  REQUIRE(out.value.efforts.size() == 3);
  for (size_t i = 0; i < 3; ++i) {
    CHECK(std::abs(out.value.positions[i] - in.positions[i]) <= kFloatRoundTripTol);
    CHECK(out.value.velocities[i] == static_cast<double>(static_cast<float>(in.velocities[i])));
    CHECK(out.value.efforts[i] == static_cast<double>(static_cast<float>(in.efforts[i])));
  }
  // The wire is the generated type's: the generated decoder reads it field by field.
  const auto msg = DecodeLcm<bot_core::joint_state_t>(bytes);
  CHECK(msg.num_joints == 3);
  CHECK(msg.joint_name[2] == "wrist_3");
}

TEST_CASE("joint state: empty arrays, no velocities, NaN passed on", "[lcm]") {
  robot::JointState empty;
  empty.utime = -5;
  std::vector<uint8_t> bytes = EncodeJointState(empty);
  auto out = DecodeJointState(bytes.data(), bytes.size());
  REQUIRE(out.ok());
  CHECK(out.value.utime == -5);
  CHECK(out.value.names.empty());
  CHECK(out.value.velocities.empty());

  robot::JointState state;
  state.names = {"a", "b"};
  state.positions = {std::numeric_limits<double>::quiet_NaN(), 1.0};
  bytes = EncodeJointState(state);
  out = DecodeJointState(bytes.data(), bytes.size());
  REQUIRE(out.ok());
  CHECK(std::isnan(out.value.positions[0]));
  CHECK(out.value.velocities == std::vector<double>{0.0, 0.0});
  CHECK(out.value.efforts == std::vector<double>{0.0, 0.0});
}

TEST_CASE("joint state: duplicate and empty names are not the wire's business", "[lcm]") {
  bot_core::joint_state_t msg;
  msg.num_joints = 2;
  msg.joint_name = {"", ""};
  msg.joint_position = {1.0f, 2.0f};
  msg.joint_velocity = {0.0f, 0.0f};
  msg.joint_effort = {0.0f, 0.0f};
  const std::vector<uint8_t> bytes = EncodeLcm(msg);
  const auto out = DecodeJointState(bytes.data(), bytes.size());
  REQUIRE(out.ok());
  CHECK(out.value.names == std::vector<std::string>{"", ""});
}

TEST_CASE("EncodeJointState rejects inconsistent states naming the field", "[lcm]") {
  robot::JointState state = FixtureJointState();
  state.positions.pop_back();
  CHECK_THROWS_WITH(EncodeJointState(state), Contains("positions has 2 entries for 3 names"));
  state = FixtureJointState();
  state.velocities = {1.0};
  CHECK_THROWS_WITH(EncodeJointState(state), Contains("velocities has 1 entries"));
  state = FixtureJointState();
  state.efforts = {1.0, 2.0, 3.0, 4.0};
  CHECK_THROWS_WITH(EncodeJointState(state), Contains("efforts has 4 entries"));
  state = FixtureJointState();
  state.names[1] = std::string("el\0bow", 6);
  CHECK_THROWS_WITH(EncodeJointState(state), Contains("names[1] holds a NUL byte"));
  state = robot::JointState{};
  state.names.assign(40000, "j");
  state.positions.assign(40000, 0.0);
  CHECK_THROWS_WITH(EncodeJointState(state), Contains("40000 joints exceed"));
}

TEST_CASE("image round trip, grey and RGB with padding", "[lcm]") {
  uint64_t seed = 7;
  for (const vision::EncodedImage& in : {FixtureImage(), RgbImage(&seed)}) {
    const std::vector<uint8_t> bytes = EncodeImage(in);
    const auto out = DecodeImage(bytes.data(), bytes.size());
    REQUIRE(out.ok());
    CHECK(out.value.utime == in.utime);
    CHECK(out.value.width == in.width);
    CHECK(out.value.height == in.height);
    CHECK(out.value.row_stride == in.row_stride);
    CHECK(out.value.format == in.format);
    CHECK(out.value.data == in.data);
  }
}

TEST_CASE("image with metadata decodes; bad metadata is invalid", "[lcm]") {
  bot_core::image_t msg;
  msg.utime = 9;
  msg.width = 2;
  msg.height = 1;
  msg.row_stride = 0;
  msg.pixelformat = bot_core::image_t::PIXEL_FORMAT_MJPEG;
  msg.data = {0xff, 0xd8, 0xff, 0xd9};
  msg.size = 4;
  bot_core::image_metadata_t exposure;
  exposure.key = "exposure_us";
  exposure.value = {1, 2};
  exposure.n = 2;
  msg.metadata = {exposure};
  msg.nmetadata = 1;
  auto bytes = EncodeLcm(msg);
  auto out = DecodeImage(bytes.data(), bytes.size());
  REQUIRE(out.ok());
  CHECK(out.value.format == vision::PixelFormat::kMjpeg);
  CHECK(out.value.data == msg.data);

  msg.metadata = {exposure, exposure};
  msg.nmetadata = 2;
  bytes = EncodeLcm(msg);
  out = DecodeImage(bytes.data(), bytes.size());
  CHECK(out.status == DecodeStatus::kInvalid);
  CHECK_THAT(out.message, Contains("metadata key 'exposure_us' repeated"));

  exposure.key = "";
  msg.metadata = {exposure};
  msg.nmetadata = 1;
  bytes = EncodeLcm(msg);
  out = DecodeImage(bytes.data(), bytes.size());
  CHECK(out.status == DecodeStatus::kInvalid);
  CHECK_THAT(out.message, Contains("metadata[0] has an empty key"));
}

// An image_t on the wire with the given header fields (generated encoder, so the wire is
// well-formed and only the content is wrong).
std::vector<uint8_t> RawImage(int32_t width, int32_t height, int32_t row_stride,
                              int32_t pixelformat, size_t size) {
  bot_core::image_t msg;
  msg.width = width;
  msg.height = height;
  msg.row_stride = row_stride;
  msg.pixelformat = pixelformat;
  msg.data.assign(size, 7);
  msg.size = static_cast<int32_t>(size);
  msg.nmetadata = 0;
  return EncodeLcm(msg);
}

TEST_CASE("invalid images: every check has its message", "[lcm]") {
  const int32_t gray = bot_core::image_t::PIXEL_FORMAT_GRAY;
  const int32_t rgb = bot_core::image_t::PIXEL_FORMAT_RGB;
  struct Case {
    std::vector<uint8_t> bytes;
    std::string message;
  };
  const std::vector<Case> cases = {
      {RawImage(0, 2, 4, gray, 8), "width 0 <= 0"},
      {RawImage(4, -1, 4, gray, 8), "height -1 <= 0"},
      {RawImage(4, 2, 4, gray, 0), "no data"},
      {RawImage(4, 2, 3, gray, 8), "row_stride 3 < width * 1 = 4"},
      {RawImage(4, 2, 11, rgb, 24), "row_stride 11 < width * 3 = 12"},
      {RawImage(4, 2, 12, rgb, 23), "row_stride * height = 24 != size 23"},
      {RawImage(4, 2, 12, rgb, 25), "row_stride * height = 24 != size 25"},
      {RawImage(4, 2, 4, bot_core::image_t::PIXEL_FORMAT_UYVY, 16), "unknown pixel format 1498831189"},
      {RawImage(4, 2, -1, bot_core::image_t::PIXEL_FORMAT_MJPEG, 16), "row_stride -1 < 0"},
  };
  for (const Case& c : cases) {
    const auto out = DecodeImage(c.bytes.data(), c.bytes.size());
    CHECK(out.status == DecodeStatus::kInvalid);
    CHECK_THAT(out.message, Contains(c.message));
  }
  vision::EncodedImage image = FixtureImage();
  image.row_stride = 2;
  CHECK_THROWS_AS(EncodeImage(image), std::invalid_argument);
  CHECK_THROWS_WITH(EncodeImage(image), Contains("row_stride 2 < width * 1 = 3"));
}

TEST_CASE("a message of another type is malformed, naming both fingerprints", "[lcm]") {
  const std::vector<uint8_t> image = EncodeImage(FixtureImage());
  const auto out = DecodeJointState(image.data(), image.size());
  CHECK(out.status == DecodeStatus::kMalformed);
  CHECK_THAT(out.message, Contains("fingerprint 0x") && Contains("0x3e377b4cebc593a4"));
}

TEST_CASE("every truncation of a valid message is malformed", "[lcm]") {
  const std::vector<uint8_t> joints = EncodeJointState(FixtureJointState());
  for (size_t n = 0; n < joints.size(); ++n) {
    const auto out = DecodeJointState(joints.data(), n);
    INFO("truncated to " << n << " of " << joints.size() << " bytes: " << out.message);
    CHECK(out.status == DecodeStatus::kMalformed);
    CHECK_FALSE(out.message.empty());
  }
  const std::vector<uint8_t> image = EncodeImage(FixtureImage());
  for (size_t n = 0; n < image.size(); ++n) {
    const auto out = DecodeImage(image.data(), n);
    INFO("truncated to " << n << " of " << image.size() << " bytes: " << out.message);
    CHECK(out.status == DecodeStatus::kMalformed);
  }
}

TEST_CASE("trailing bytes are malformed", "[lcm]") {
  std::vector<uint8_t> joints = EncodeJointState(FixtureJointState());
  joints.push_back(0);
  const auto out = DecodeJointState(joints.data(), joints.size());
  CHECK(out.status == DecodeStatus::kMalformed);
  CHECK_THAT(out.message, Contains("1 trailing bytes"));
}

TEST_CASE("length fields that lie are caught before the generated decoder runs", "[lcm]") {
  // Byte offsets after the 8-byte fingerprint: joint_state_t num_joints at 16, the first name
  // length at 18; image_t size at 32.
  std::vector<uint8_t> joints = EncodeJointState(FixtureJointState());
  joints[16] = 0xff;  // num_joints = -253
  auto out = DecodeJointState(joints.data(), joints.size());
  CHECK(out.status == DecodeStatus::kMalformed);
  CHECK_THAT(out.message, Contains("num_joints is negative"));

  joints = EncodeJointState(FixtureJointState());
  joints[18] = joints[19] = joints[20] = joints[21] = 0;  // name length 0: no room for the NUL
  out = DecodeJointState(joints.data(), joints.size());
  CHECK(out.status == DecodeStatus::kMalformed);
  CHECK_THAT(out.message, Contains("joint_name has length 0"));

  std::vector<uint8_t> image = EncodeImage(FixtureImage());
  image[32] = 0x7f;  // size ~ 2^31: would allocate 2 GB in the generated decoder
  auto img = DecodeImage(image.data(), image.size());
  CHECK(img.status == DecodeStatus::kMalformed);
  CHECK_THAT(img.message, Contains("size = ") && Contains("only 12 left"));
}

TEST_CASE("seeded garbage and mutations never crash the decoders", "[lcm]") {
  const int seed = GENERATE(range(0, 20));
  uint64_t state = static_cast<uint64_t>(seed) * 7919u + 1u;
  auto byte = [&state]() { return static_cast<uint8_t>(core::Uniform01(&state) * 256.0); };
  // Uniform in [8, n): any byte after the fingerprint.
  auto after_hash = [&state](size_t n) {
    return 8 + static_cast<size_t>(core::Uniform01(&state) * static_cast<double>(n - 8));
  };
  const std::vector<uint8_t> joints = EncodeJointState(FixtureJointState());
  const std::vector<uint8_t> image = EncodeImage(RgbImage(&state));
  int decoded = 0;
  for (int trial = 0; trial < 200; ++trial) {
    // Pure garbage, then garbage behind the right fingerprint (reaches the scanner).
    std::vector<uint8_t> junk(static_cast<size_t>(core::Uniform01(&state) * 200.0));
    for (uint8_t& b : junk) b = byte();
    std::vector<uint8_t> behind_hash(joints.begin(), joints.begin() + 8);
    behind_hash.insert(behind_hash.end(), junk.begin(), junk.end());
    // A valid message with a few bytes overwritten.
    std::vector<uint8_t> mutated_joints = joints;
    std::vector<uint8_t> mutated_image = image;
    for (int k = 0; k < 3; ++k) {
      mutated_joints[after_hash(joints.size())] = byte();
      mutated_image[after_hash(image.size())] = byte();
    }
    for (const auto* bytes : {&junk, &behind_hash, &mutated_joints}) {
      const auto out = DecodeJointState(bytes->data(), bytes->size());
      CHECK(out.ok() == out.message.empty());
      decoded += out.ok() ? 1 : 0;
    }
    for (const auto* bytes : {&junk, &mutated_image}) {
      const auto out = DecodeImage(bytes->data(), bytes->size());
      CHECK(out.ok() == out.message.empty());
      if (out.ok()) CHECK(out.value.data.size() >= static_cast<size_t>(out.value.row_stride) *
                                                       static_cast<size_t>(out.value.height));
    }
  }
  // Mutations of float payloads keep the wire valid: some must decode, or the fuzz only ever
  // exercised the first failing check.
  CHECK(decoded > 0);
}

TEST_CASE("handeye output types round trip through the generated code", "[lcm]") {
  handeye::estimate_t estimate;
  estimate.utime = 123;
  estimate.sequence = 4;
  estimate.status = handeye::estimate_t::STATUS_CONVERGED;
  estimate.setup = handeye::estimate_t::SETUP_EYE_TO_HAND;
  estimate.solver = handeye::estimate_t::SOLVER_REFINED;
  for (int i = 0; i < 3; ++i) estimate.translation[i] = 0.1 * (i + 1);
  for (int i = 0; i < 4; ++i) estimate.quaternion[i] = 0.5;
  estimate.scale = 1.25;
  estimate.scale_stddev = 0.01;
  estimate.scale_known = false;
  for (int i = 0; i < 36; ++i) estimate.covariance[i] = i * 1e-6;
  estimate.motions_used = 10;
  estimate.stations_used = 5;
  estimate.stations_rejected = 2;
  estimate.residual_rotation_rms_rad = 1e-3;
  estimate.residual_translation_rms_m = 2e-3;
  const auto e = DecodeLcm<handeye::estimate_t>(EncodeLcm(estimate));
  CHECK(EncodeLcm(e) == EncodeLcm(estimate));
  CHECK(e.covariance[35] == 35e-6);
  CHECK(e.status == handeye::estimate_t::STATUS_CONVERGED);

  handeye::conditioning_t conditioning;
  conditioning.utime = 123;
  conditioning.sequence = 4;
  for (int i = 0; i < 9; ++i) conditioning.rotation_eigenvalues[i] = i;
  for (int i = 0; i < 3; ++i) {
    conditioning.translation_eigenvalues[i] = i + 0.5;
    conditioning.free_axis[i] = i == 2 ? 1.0 : 0.0;
    conditioning.rotation_stddev_rad[i] = 1e-3;
    conditioning.translation_stddev_m[i] = 1e-2;
    conditioning.next_rotation_axis_ee[i] = i == 0 ? 1.0 : 0.0;
  }
  conditioning.rotation_gap = 1.0;
  conditioning.rotation_observability = handeye::conditioning_t::OBSERVABLE_FULL;
  conditioning.translation_observability = handeye::conditioning_t::OBSERVABLE_LINE;
  conditioning.scale_observability = handeye::conditioning_t::OBSERVABLE_NONE;
  const auto c = DecodeLcm<handeye::conditioning_t>(EncodeLcm(conditioning));
  CHECK(EncodeLcm(c) == EncodeLcm(conditioning));
  CHECK(c.translation_observability == handeye::conditioning_t::OBSERVABLE_LINE);

  handeye::command_t command;
  command.utime = 5;
  command.request_id = 77;
  command.command = handeye::command_t::COMMAND_PAUSE;
  const auto k = DecodeLcm<handeye::command_t>(EncodeLcm(command));
  CHECK(k.request_id == 77);
  CHECK(k.command == handeye::command_t::COMMAND_PAUSE);

  handeye::status_t status{};
  status.utime = 6;
  status.frames_received = 100;
  status.rejected_decode = 3;
  status.tracker_state = handeye::status_t::TRACKER_LOST;
  status.paused = true;
  status.last_request_id = 77;
  status.image_queue_depth = 2;
  status.latency_max_us = 12000;
  status.estimate_status = handeye::estimate_t::STATUS_DEGRADED;
  status.note = "stations 7, 8, 9 disagree with the estimate";
  const auto s = DecodeLcm<handeye::status_t>(EncodeLcm(status));
  CHECK(EncodeLcm(s) == EncodeLcm(status));
  CHECK(s.paused);
  CHECK(s.latency_max_us == 12000);
  CHECK(s.note == status.note);
}

// Runs the script and returns its "type hex" lines.
std::map<std::string, std::string> RunPythonEncoder() {
  const std::string command = std::string("PYTHONPATH='") + HANDEYE_LCMTYPES_PYTHON_DIR +
                              "' python3 '" + HANDEYE_LCM_PYTHON_SCRIPT + "'";
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(::popen(command.c_str(), "r"), ::pclose);
  REQUIRE(pipe != nullptr);
  std::string output;
  char buffer[4096];
  while (std::fgets(buffer, sizeof(buffer), pipe.get()) != nullptr) output += buffer;
  const int status = ::pclose(pipe.release());
  INFO("python3 output:\n" << output);
  REQUIRE(status == 0);
  std::map<std::string, std::string> lines;
  std::istringstream in(output);
  std::string type, hex;
  while (in >> type >> hex) lines[type] = hex;
  return lines;
}

TEST_CASE("the generated Python bindings encode the bytes C++ encodes", "[lcm][python]") {
  const std::map<std::string, std::string> python = RunPythonEncoder();
  REQUIRE(python.count("joint_state_t") == 1);
  REQUIRE(python.count("image_t") == 1);
  CHECK(python.at("joint_state_t") == Hex(EncodeJointState(FixtureJointState())));
  CHECK(python.at("image_t") == Hex(EncodeImage(FixtureImage())));
  // And what Python wrote decodes here.
  const std::vector<uint8_t> joints = Bytes(python.at("joint_state_t"));
  const auto out = DecodeJointState(joints.data(), joints.size());
  REQUIRE(out.ok());
  CHECK(out.value.names == FixtureJointState().names);
}

}  // namespace
}  // namespace handeye::io
