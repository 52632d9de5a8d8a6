#include "handeye/io/calibration_json.h"

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "handeye/core/lie.h"
#include "support/matchers.h"

namespace handeye::io {
namespace {

using Catch::Matchers::Contains;
using Json = nlohmann::json;
using test::IsMatrixNear;
using test::IsometryNear;

// X goes through a quaternion: a few ulps of rotation, translation exact.
constexpr double kRoundTripRotTol = 1e-15;
constexpr double kRoundTripTransTol = 0.0;
constexpr const char* kOrigin = "state/calibration.json";

// Every field set to a distinct value. The rotation is near pi about an axis with a negative
// x component: Eigen's matrix-to-quaternion conversion then returns w < 0, which ToJson must
// flip.
CalibrationReport SampleReport(core::Setup setup) {
  CalibrationReport r;
  r.setup = setup;
  r.status = core::HandEyeSolution::Status::kFull;
  r.message = "full solution from 42 pairs";
  r.X = core::MakeIsometry(3.0 * Eigen::Vector3d(-0.8, 0.5, 0.33).normalized(),
                           Eigen::Vector3d(0.1, -0.25, 0.0625));
  r.observability.motion_case = core::MotionCase::kGeneral;
  r.observability.rotation = true;
  r.observability.translation = core::TranslationObservability::kFull;
  r.observability.scale = true;
  for (int i = 0; i < 9; ++i) r.conditioning.rotation_eigenvalues(i) = 1e-9 * std::pow(10, i) / 3;
  r.conditioning.translation_eigenvalues = Eigen::Vector3d(0.1, 0.2, 1.0 / 7.0);
  r.conditioning.rotation_gap = 0.123456789012345678;
  r.conditioning.rotation_excitation_rad = 0.7;
  r.conditioning.axis_spread_rad = 0.3;
  r.residuals.rotation_deg_rms = 0.0123;
  r.residuals.translation_m_rms = 0.00045;
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) r.covariance(i, j) = 1e-6 / (1.0 + i + j);
  }
  r.motions_used = 42;
  r.motions_rejected = 3;
  r.method = "two-step";
  r.stations_total = 15;
  r.stations_used = 14;
  r.stations_rejected = {{4, 4'000'000, "whitened residual 3.1e+09 above the chi-square(6) threshold 24.1"}};
  r.noise = core::PoseNoise{0.0011, 0.0009, 0.0021, 0.0048};
  r.noise_estimated = true;
  r.time_offset_s = -0.0123;
  r.time_offset_std_s = 0.0004;
  r.time_offset_estimated = true;
  return r;
}

// A partial eye-to-hand SfM result: translation known up to a line, a scale, unobservable
// directions.
CalibrationReport PartialReport() {
  CalibrationReport r = SampleReport(core::Setup::kEyeToHand);
  r.status = core::HandEyeSolution::Status::kPartial;
  r.observability.motion_case = core::MotionCase::kSingleAxis;
  r.observability.translation = core::TranslationObservability::kLine;
  r.observability.free_axis = Eigen::Vector3d(0.0, 0.6, 0.8);
  r.observability.scale = false;
  r.scale = 0.0254;
  r.scales = {0.0254, 0.031};  // two tracking segments
  core::Vector6d direction;
  direction << 0, 0, 0, 0, 0.6, 0.8;
  r.conditioning.unobservable = {direction, core::Vector6d::Unit(2)};
  r.method = "joint";
  return r;
}

std::vector<double> Values(const Json& array) { return array.get<std::vector<double>>(); }

template <typename Derived>
std::vector<double> Values(const Eigen::MatrixBase<Derived>& v) {
  return std::vector<double>(v.derived().data(), v.derived().data() + v.size());
}

void CheckSameReport(const CalibrationReport& actual, const CalibrationReport& expected) {
  CHECK(actual.setup == expected.setup);
  CHECK(actual.status == expected.status);
  CHECK(actual.message == expected.message);
  CHECK_THAT(actual.X, IsometryNear(expected.X, kRoundTripRotTol, kRoundTripTransTol));
  CHECK(actual.scale == expected.scale);
  CHECK(actual.scales == expected.scales);
  CHECK(actual.observability.motion_case == expected.observability.motion_case);
  CHECK(actual.observability.rotation == expected.observability.rotation);
  CHECK(actual.observability.translation == expected.observability.translation);
  CHECK(actual.observability.free_axis == expected.observability.free_axis);
  CHECK(actual.observability.scale == expected.observability.scale);
  // Shortest round-trip printing: every double comes back bit for bit.
  CHECK(actual.conditioning.rotation_eigenvalues == expected.conditioning.rotation_eigenvalues);
  CHECK(actual.conditioning.translation_eigenvalues ==
        expected.conditioning.translation_eigenvalues);
  CHECK(actual.conditioning.rotation_gap == expected.conditioning.rotation_gap);
  CHECK(actual.conditioning.rotation_excitation_rad ==
        expected.conditioning.rotation_excitation_rad);
  CHECK(actual.conditioning.axis_spread_rad == expected.conditioning.axis_spread_rad);
  CHECK(actual.conditioning.unobservable == expected.conditioning.unobservable);
  CHECK(actual.residuals.rotation_deg_rms == expected.residuals.rotation_deg_rms);
  CHECK(actual.residuals.translation_m_rms == expected.residuals.translation_m_rms);
  CHECK(actual.covariance == expected.covariance);
  CHECK(actual.motions_used == expected.motions_used);
  CHECK(actual.motions_rejected == expected.motions_rejected);
  CHECK(actual.method == expected.method);
  CHECK(actual.stations_total == expected.stations_total);
  CHECK(actual.stations_used == expected.stations_used);
  REQUIRE(actual.stations_rejected.size() == expected.stations_rejected.size());
  for (size_t k = 0; k < actual.stations_rejected.size(); ++k) {
    CHECK(actual.stations_rejected[k].index == expected.stations_rejected[k].index);
    CHECK(actual.stations_rejected[k].utime == expected.stations_rejected[k].utime);
    CHECK(actual.stations_rejected[k].reason == expected.stations_rejected[k].reason);
  }
  REQUIRE(actual.noise.has_value() == expected.noise.has_value());
  if (actual.noise) {
    CHECK(actual.noise->robot_rot_rad == expected.noise->robot_rot_rad);
    CHECK(actual.noise->camera_trans_m == expected.noise->camera_trans_m);
  }
  CHECK(actual.noise_estimated == expected.noise_estimated);
  CHECK(actual.time_offset_s == expected.time_offset_s);
  CHECK(actual.time_offset_estimated == expected.time_offset_estimated);
}

// The sample report's JSON after `edit`.
std::string Edited(const std::function<void(Json&)>& edit) {
  Json doc = Json::parse(ToJson(SampleReport(core::Setup::kEyeInHand)));
  edit(doc);
  return doc.dump(2);
}

// what() of the InputError that parsing `text` throws.
std::string ParseError(const std::string& text) {
  try {
    ParseCalibrationJson(text, kOrigin);
  } catch (const InputError& e) {
    return e.what();
  }
  FAIL("ParseCalibrationJson did not throw InputError");
  return {};
}

std::string Problem(const std::string& reason) { return std::string(kOrigin) + ": " + reason; }

TEST_CASE("Files without stations, noise and time offset still parse", "[calibration_json]") {
  const std::string text = Edited([](Json& doc) {
    doc.erase("stations");
    doc.erase("noise");
    doc.erase("time_offset");
  });
  const CalibrationReport r = ParseCalibrationJson(text, kOrigin);
  CHECK(r.stations_rejected.empty());
  CHECK_FALSE(r.noise.has_value());
  CHECK_FALSE(r.time_offset_estimated);
}

TEST_CASE("A rejected station without its reason is named in the problem", "[calibration_json]") {
  const std::string text = Edited([](Json& doc) { doc["stations"]["rejected"][0].erase("reason"); });
  CHECK_THAT(ParseError(text), Catch::Contains("stations.rejected[0]"));
}

TEST_CASE("ToJson writes the calibration.json schema", "[calibration_json]") {
  const CalibrationReport r = SampleReport(core::Setup::kEyeInHand);
  const std::string text = ToJson(r);
  CHECK(text.rfind("{\n  \"setup\": \"eye-in-hand\",\n", 0) == 0);
  CHECK(text.back() == '\n');
  const Json doc = Json::parse(text);

  std::vector<std::string> keys;
  for (const auto& item : doc.items()) keys.push_back(item.key());
  std::sort(keys.begin(), keys.end());
  CHECK(keys == std::vector<std::string>{"T_ee_cam", "conditioning", "covariance", "message",
                                         "method", "motions", "noise", "observability",
                                         "residuals", "scale", "scale_stddev", "scales", "setup", "stations",
                                         "status", "time_offset"});
  CHECK(doc["status"] == "full");
  CHECK(doc["message"] == r.message);

  const Json& x = doc["T_ee_cam"];
  CHECK(Values(x["translation"]) == Values(r.X.translation()));
  const std::vector<double> q = Values(x["quaternion_xyzw"]);
  REQUIRE(q.size() == 4);
  REQUIRE(Eigen::Quaterniond(r.X.linear()).w() < 0.0);  // the case that needs the flip
  CHECK(q[3] >= 0.0);
  const Eigen::Matrix3d R_from_q = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).toRotationMatrix();
  CHECK_THAT(R_from_q, IsMatrixNear(Eigen::Matrix3d(r.X.linear()), 1e-15));
  REQUIRE(x["matrix"].size() == 4);
  for (int row = 0; row < 4; ++row) {
    CHECK(Values(x["matrix"][row]) == Values(Eigen::Vector4d(r.X.matrix().row(row))));
  }
  CHECK(doc["scale"].is_null());

  const Json& o = doc["observability"];
  CHECK(o["rotation"] == true);
  CHECK(o["translation"] == "full");
  CHECK(o["free_axis"].is_null());
  CHECK(o["scale"] == true);

  const Json& c = doc["conditioning"];
  CHECK(Values(c["rotation_eigenvalues"]) == Values(r.conditioning.rotation_eigenvalues));
  CHECK(Values(c["translation_eigenvalues"]) == Values(r.conditioning.translation_eigenvalues));
  CHECK(c["rotation_gap"].get<double>() == r.conditioning.rotation_gap);
  CHECK(c["rotation_excitation_rad"].get<double>() == 0.7);
  CHECK(c["axis_spread_rad"].get<double>() == 0.3);
  CHECK(c["unobservable"] == Json::array());
  CHECK(c["motion_case"] == "general");

  CHECK(doc["residuals"]["rotation_deg_rms"].get<double>() == 0.0123);
  CHECK(doc["residuals"]["translation_m_rms"].get<double>() == 0.00045);
  REQUIRE(doc["covariance"].size() == 6);
  for (int row = 0; row < 6; ++row) {
    CHECK(Values(doc["covariance"][row]) == Values(core::Vector6d(r.covariance.row(row))));
  }
  CHECK(doc["motions"]["used"] == 42);
  CHECK(doc["motions"]["rejected"] == 3);
  CHECK(doc["method"] == "two-step");
}

TEST_CASE("ToJson of a partial eye-to-hand result with scale and a free axis",
          "[calibration_json]") {
  const CalibrationReport r = PartialReport();
  const Json doc = Json::parse(ToJson(r));
  CHECK(doc["setup"] == "eye-to-hand");
  CHECK(doc.contains("T_base_cam"));
  CHECK(!doc.contains("T_ee_cam"));
  CHECK(doc["status"] == "partial");
  CHECK(doc["scale"].get<double>() == 0.0254);
  CHECK(doc["observability"]["translation"] == "line");
  CHECK(Values(doc["observability"]["free_axis"]) == std::vector<double>{0.0, 0.6, 0.8});
  CHECK(doc["observability"]["scale"] == false);
  CHECK(doc["conditioning"]["motion_case"] == "single-axis");
  REQUIRE(doc["conditioning"]["unobservable"].size() == 2);
  CHECK(Values(doc["conditioning"]["unobservable"][1]) ==
        std::vector<double>{0, 0, 1, 0, 0, 0});
}

TEST_CASE("Calibration JSON round trips", "[calibration_json]") {
  const CalibrationReport r = GENERATE(SampleReport(core::Setup::kEyeInHand),
                                       SampleReport(core::Setup::kEyeToHand), PartialReport());
  const std::string text = ToJson(r);
  const CalibrationReport parsed = ParseCalibrationJson(text, kOrigin);
  CheckSameReport(parsed, r);
  // Writing what was read changes nothing but the last bits of the rotation.
  CheckSameReport(ParseCalibrationJson(ToJson(parsed), kOrigin), r);
}

TEST_CASE("Calibration JSON: every motion case and translation name round trips",
          "[calibration_json]") {
  using core::MotionCase;
  using core::TranslationObservability;
  for (MotionCase m : {MotionCase::kInsufficient, MotionCase::kPureTranslation,
                       MotionCase::kSingleAxis, MotionCase::kPureRotation, MotionCase::kGeneral}) {
    for (TranslationObservability t : {TranslationObservability::kNone,
                                       TranslationObservability::kLine,
                                       TranslationObservability::kFull}) {
      CalibrationReport r = PartialReport();
      r.observability.motion_case = m;
      r.observability.translation = t;
      if (t != TranslationObservability::kLine) r.observability.free_axis.setZero();
      const CalibrationReport parsed = ParseCalibrationJson(ToJson(r), kOrigin);
      CHECK(parsed.observability.motion_case == m);
      CHECK(parsed.observability.translation == t);
    }
  }
}

TEST_CASE("Calibration JSON: non-finite diagnostics are written as null and read as NaN",
          "[calibration_json]") {
  CalibrationReport r = SampleReport(core::Setup::kEyeInHand);
  r.covariance(2, 3) = std::numeric_limits<double>::quiet_NaN();
  r.conditioning.rotation_gap = std::numeric_limits<double>::infinity();
  r.residuals.translation_m_rms = std::numeric_limits<double>::quiet_NaN();
  const std::string text = ToJson(r);
  const Json doc = Json::parse(text);
  CHECK(doc["covariance"][2][3].is_null());
  CHECK(doc["conditioning"]["rotation_gap"].is_null());
  const CalibrationReport parsed = ParseCalibrationJson(text, kOrigin);
  CHECK(std::isnan(parsed.covariance(2, 3)));
  CHECK(std::isnan(parsed.conditioning.rotation_gap));
  CHECK(std::isnan(parsed.residuals.translation_m_rms));
  CHECK(parsed.covariance(2, 2) == r.covariance(2, 2));
}

TEST_CASE("Calibration JSON: message is optional, unknown keys are ignored",
          "[calibration_json]") {
  const CalibrationReport parsed = ParseCalibrationJson(Edited([](Json& doc) {
                                                          doc.erase("message");
                                                          doc["written_by"] = "handeyed 0.2";
                                                        }),
                                                        kOrigin);
  CHECK(parsed.message.empty());
  CHECK(parsed.motions_used == 42);
}

TEST_CASE("Calibration JSON: syntax error names the line", "[calibration_json]") {
  const std::string message =
      ParseError("{\n  \"setup\": \"eye-in-hand\",\n  \"status\" \"full\"\n}");
  CHECK_THAT(message, Contains(std::string(kOrigin) + ":3: invalid JSON: ") &&
                          Contains("syntax error"));
  CHECK_THAT(ParseError(""), Contains(std::string(kOrigin) + ":1: invalid JSON"));
}

TEST_CASE("Calibration JSON: top level must be an object", "[calibration_json]") {
  CHECK(ParseError("[1, 2]") == Problem("expected a JSON object at the top level"));
}

TEST_CASE("Calibration JSON: missing key", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["residuals"].erase("translation_m_rms"); })) ==
        Problem("missing key \"residuals.translation_m_rms\""));
  CHECK(ParseError(Edited([](Json& doc) { doc.erase("covariance"); })) ==
        Problem("missing key \"covariance\""));
}

TEST_CASE("Calibration JSON: the transform key follows the setup", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["setup"] = "eye-to-hand"; })) ==
        Problem("missing key \"T_base_cam\""));
}

TEST_CASE("Calibration JSON: unknown setup name", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["setup"] = "eye-on-hand"; })) ==
        Problem("key \"setup\": expected one of \"eye-in-hand\", \"eye-to-hand\", got "
                "\"eye-on-hand\""));
}

TEST_CASE("Calibration JSON: unknown enum names", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["observability"]["translation"] = "partial"; })) ==
        Problem("key \"observability.translation\": expected one of \"full\", \"line\", "
                "\"none\", got \"partial\""));
  CHECK(ParseError(Edited([](Json& doc) { doc["conditioning"]["motion_case"] = "planar"; })) ==
        Problem("key \"conditioning.motion_case\": expected one of \"insufficient\", "
                "\"pure-translation\", \"single-axis\", \"pure-rotation\", \"general\", got "
                "\"planar\""));
  CHECK(ParseError(Edited([](Json& doc) { doc["status"] = "ok"; })) ==
        Problem("key \"status\": expected one of \"full\", \"partial\", \"insufficient\", got "
                "\"ok\""));
}

TEST_CASE("Calibration JSON: wrong value type", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["observability"]["rotation"] = "yes"; })) ==
        Problem("key \"observability.rotation\": expected true or false, got \"yes\""));
  CHECK(ParseError(Edited([](Json& doc) { doc["residuals"]["rotation_deg_rms"] = "0.1"; })) ==
        Problem("key \"residuals.rotation_deg_rms\": expected a number, got \"0.1\""));
  CHECK(ParseError(Edited([](Json& doc) { doc["method"] = 2; })) ==
        Problem("key \"method\": expected a string, got 2"));
  CHECK(ParseError(Edited([](Json& doc) { doc["motions"] = 45; })) ==
        Problem("key \"motions\": expected an object"));
}

TEST_CASE("Calibration JSON: wrong array sizes", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) {
          doc["conditioning"]["rotation_eigenvalues"].erase(0);
        })) == Problem("key \"conditioning.rotation_eigenvalues\": expected an array of 9 "
                       "numbers, got an array of 8"));
  CHECK(ParseError(Edited([](Json& doc) { doc["covariance"][4].push_back(0.0); })) ==
        Problem("key \"covariance[4]\": expected a row of 6 numbers, got an array of 7"));
  CHECK(ParseError(Edited([](Json& doc) { doc["T_ee_cam"]["translation"] = {1, 2}; })) ==
        Problem("key \"T_ee_cam.translation\": expected an array of 3 numbers, got an array "
                "of 2"));
  CHECK(ParseError(Edited([](Json& doc) { doc["conditioning"]["unobservable"] = {{1, 0}}; })) ==
        Problem("key \"conditioning.unobservable[0]\": expected an array of 6 numbers, got an "
                "array of 2"));
}

TEST_CASE("Calibration JSON: null is rejected in the transform", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["T_ee_cam"]["translation"][1] = nullptr; })) ==
        Problem("key \"T_ee_cam.translation[1]\": expected a number, got null"));
}

TEST_CASE("Calibration JSON: quaternion far from unit norm", "[calibration_json]") {
  CHECK_THAT(ParseError(Edited([](Json& doc) {
               doc["T_ee_cam"]["quaternion_xyzw"] = {0.0, 0.0, 0.0, 2.0};
             })),
             Contains(Problem("key \"T_ee_cam.quaternion_xyzw\": norm 2 is more than 0.001 "
                              "from 1")));
}

TEST_CASE("Calibration JSON: matrix disagreeing with translation and quaternion",
          "[calibration_json]") {
  CHECK_THAT(ParseError(Edited([](Json& doc) { doc["T_ee_cam"]["matrix"][0][3] = 0.2; })),
             Contains(Problem("key \"T_ee_cam.matrix\": disagrees with translation and "
                              "quaternion_xyzw (largest difference 0.1")));
}

TEST_CASE("Calibration JSON: a line translation needs a free axis", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["observability"]["translation"] = "line"; })) ==
        Problem("key \"observability.free_axis\": must be [x, y, z] when translation is "
                "\"line\""));
}

TEST_CASE("Calibration JSON: scale must be positive or null", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["scale"] = -1.5; })) ==
        Problem("key \"scale\": expected a positive number or null, got -1.5"));
}

TEST_CASE("Calibration JSON: motion counts are non-negative integers", "[calibration_json]") {
  CHECK(ParseError(Edited([](Json& doc) { doc["motions"]["used"] = -1; })) ==
        Problem("key \"motions.used\": expected a non-negative integer, got -1"));
  CHECK(ParseError(Edited([](Json& doc) { doc["motions"]["rejected"] = 2.5; })) ==
        Problem("key \"motions.rejected\": expected a non-negative integer, got 2.5"));
}

TEST_CASE("Calibration JSON: several problems are reported together", "[calibration_json]") {
  const std::string message = ParseError(Edited([](Json& doc) {
    doc.erase("method");
    doc["observability"]["scale"] = 1;
    doc["covariance"][0][0] = "x";
    doc["motions"].erase("used");
  }));
  CHECK(message == Problem("key \"observability.scale\": expected true or false, got 1") + "\n" +
                       Problem("key \"covariance[0][0]\": expected a number, got \"x\"") +
                       "\n" + Problem("missing key \"motions.used\"") + "\n" +
                       Problem("missing key \"method\""));
}

}  // namespace
}  // namespace handeye::io
