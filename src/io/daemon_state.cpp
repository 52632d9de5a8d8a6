#include "handeye/io/daemon_state.h"

#include <cmath>
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "handeye/io/pose_file.h"

namespace handeye::io {
namespace {

using Json = nlohmann::ordered_json;

constexpr const char* kFormat = "handeyed-state";
constexpr int kVersion = 2;

std::string Fnv1a64Hex(const std::string& text) {
  uint64_t h = 14695981039346656037ULL;
  for (const unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  char out[17];
  std::snprintf(out, sizeof(out), "%016llx", static_cast<unsigned long long>(h));
  return out;
}

Json PoseToJson(const Eigen::Isometry3d& T) {
  Json a = Json::array();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) a.push_back(T.matrix()(r, c));
  }
  return a;
}

bool PoseFromJson(const Json& a, Eigen::Isometry3d* T) {
  if (!a.is_array() || a.size() != 16) return false;
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      const Json& v = a[static_cast<size_t>(4 * r + c)];
      if (!v.is_number()) return false;
      m(r, c) = v.get<double>();
    }
  }
  if (!m.allFinite() || !m.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1), 1e-12)) return false;
  const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
  if (!(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-9) || R.determinant() < 0.0) {
    return false;
  }
  T->matrix() = m;
  return true;
}

// The members the checksum covers, in their order.
Json Body(const DaemonState& state) {
  Json body;
  body["format"] = kFormat;
  body["version"] = kVersion;
  body["setup"] = state.setup == core::Setup::kEyeInHand ? "eye-in-hand" : "eye-to-hand";
  body["scale"] = state.metric ? "metric" : "unknown";
  body["estimates_published"] = state.estimates_published;
  Json stations = Json::array();
  for (const core::Station& s : state.stations) {
    Json j;
    j["utime"] = s.utime;
    j["segment"] = s.segment;
    j["T_base_ee"] = PoseToJson(s.T_base_ee);
    j["T_cam_ref"] = PoseToJson(s.T_cam_ref);
    if (!s.camera_covariance.isZero(0.0)) {
      Json c = Json::array();
      for (int r = 0; r < 6; ++r) {
        for (int k = 0; k < 6; ++k) c.push_back(s.camera_covariance(r, k));
      }
      j["camera_covariance"] = std::move(c);
    }
    stations.push_back(std::move(j));
  }
  body["stations"] = std::move(stations);
  return body;
}

[[noreturn]] void Refuse(const std::string& origin, const std::string& why) {
  throw InputError({{origin, 0, why}});
}

}  // namespace

std::string DaemonStateToJson(const DaemonState& state) {
  Json body = Body(state);
  const std::string checksum = Fnv1a64Hex(body.dump());
  body["checksum"] = checksum;
  return body.dump(1) + "\n";
}

DaemonState ParseDaemonState(const std::string& text, const std::string& origin) {
  Json j;
  try {
    j = Json::parse(text);
  } catch (const Json::exception& e) {
    Refuse(origin, std::string("not JSON: ") + e.what());
  }
  if (!j.is_object()) Refuse(origin, "not a JSON object");
  if (!j.contains("format") || j["format"] != kFormat) Refuse(origin, "not a handeyed state file");
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"] != kVersion) {
    Refuse(origin, "unsupported state version (this handeyed reads version " +
                       std::to_string(kVersion) + ")");
  }
  if (!j.contains("checksum") || !j["checksum"].is_string()) Refuse(origin, "no checksum");
  const std::string checksum = j["checksum"].get<std::string>();
  Json body = j;
  body.erase("checksum");
  if (Fnv1a64Hex(body.dump()) != checksum) Refuse(origin, "checksum mismatch (file damaged)");

  DaemonState state;
  if (!body.contains("setup") || !body["setup"].is_string()) Refuse(origin, "no setup");
  const std::string setup = body["setup"].get<std::string>();
  if (setup == "eye-in-hand") {
    state.setup = core::Setup::kEyeInHand;
  } else if (setup == "eye-to-hand") {
    state.setup = core::Setup::kEyeToHand;
  } else {
    Refuse(origin, "unknown setup '" + setup + "'");
  }
  if (!body.contains("scale") || !body["scale"].is_string()) Refuse(origin, "no scale");
  const std::string scale = body["scale"].get<std::string>();
  if (scale != "metric" && scale != "unknown") {
    Refuse(origin, "scale must be metric or unknown, got '" + scale + "'");
  }
  state.metric = scale == "metric";
  if (!body.contains("estimates_published") || !body["estimates_published"].is_number_integer()) {
    Refuse(origin, "no estimates_published");
  }
  state.estimates_published = body["estimates_published"].get<int64_t>();
  if (!body.contains("stations") || !body["stations"].is_array()) Refuse(origin, "no stations");
  for (size_t i = 0; i < body["stations"].size(); ++i) {
    const Json& s = body["stations"][i];
    const std::string where = "stations[" + std::to_string(i) + "]";
    core::Station st;
    if (!s.is_object() || !s.contains("utime") || !s["utime"].is_number_integer() ||
        !s.contains("segment") || !s["segment"].is_number_integer() || !s.contains("T_base_ee") ||
        !s.contains("T_cam_ref")) {
      Refuse(origin, where + " lacks utime, segment or a pose");
    }
    st.utime = s["utime"].get<int64_t>();
    st.segment = s["segment"].get<int>();
    if (!PoseFromJson(s["T_base_ee"], &st.T_base_ee) || !PoseFromJson(s["T_cam_ref"], &st.T_cam_ref)) {
      Refuse(origin, where + ": a pose is not 16 numbers of a finite rigid transform");
    }
    if (s.contains("camera_covariance")) {
      const Json& c = s["camera_covariance"];
      bool ok = c.is_array() && c.size() == 36;
      for (size_t k = 0; ok && k < 36; ++k) {
        ok = c[k].is_number() && std::isfinite(c[k].get<double>());
        if (ok) st.camera_covariance(static_cast<int>(k / 6), static_cast<int>(k % 6)) = c[k].get<double>();
      }
      if (!ok || !st.camera_covariance.isApprox(st.camera_covariance.transpose())) {
        Refuse(origin, where + ": camera_covariance is not 36 finite numbers of a symmetric matrix");
      }
    }
    state.stations.push_back(st);
  }
  return state;
}

}  // namespace handeye::io
