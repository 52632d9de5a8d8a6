#include "handeye/io/scenario_file.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <map>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace handeye::io {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Collects every problem of one YAML document with the line of the offending node, so that a
// user fixes them all in one pass. Values are checked where they are read.
class YamlReader {
 public:
  explicit YamlReader(std::string path) : path_(std::move(path)) {}

  void Problem(const YAML::Node& node, const std::string& reason) {
    problems_.push_back({path_, LineOf(node), reason});
  }
  // 1-based line of a node, 0 when unknown.
  static int LineOf(const YAML::Node& node) {
    const YAML::Mark mark = node.Mark();
    return mark.line >= 0 ? mark.line + 1 : 0;
  }
  std::vector<InputProblem>& problems() { return problems_; }
  const std::string& path() const { return path_; }

  // Every key of `map` must be one of `allowed`; `where` names the section ("camera").
  void CheckKeys(const YAML::Node& map, const std::string& where,
                 std::initializer_list<const char*> allowed) {
    if (!map.IsMap()) return;
    std::map<std::string, int> seen;  // key -> line of its first occurrence
    for (const auto& entry : map) {
      const std::string key = entry.first.Scalar();
      const auto [first, inserted] = seen.emplace(key, LineOf(entry.first));
      if (!inserted) {
        Problem(entry.first, "duplicate key '" + Join(where, key) + "' (first on line " +
                                 std::to_string(first->second) + ")");
      }
      bool known = false;
      std::string list;
      for (const char* a : allowed) {
        known = known || key == a;
        list += list.empty() ? a : std::string(", ") + a;
      }
      if (!known) {
        Problem(entry.first, "unknown key '" + Join(where, key) + "' (expected one of: " + list + ")");
      }
    }
  }

  // A section that must be a map when present; returns an undefined-like empty node otherwise.
  YAML::Node Section(const YAML::Node& parent, const char* key, const std::string& where,
                     bool required) {
    const YAML::Node node = parent.IsMap() ? parent[key] : YAML::Node();
    if (!node.IsDefined() || node.IsNull()) {
      if (required) Problem(parent, "missing key '" + Join(where, key) + "'");
      return YAML::Node(YAML::NodeType::Undefined);
    }
    if (!node.IsMap()) {
      Problem(node, "'" + Join(where, key) + "' must be a map");
      return YAML::Node(YAML::NodeType::Undefined);
    }
    return node;
  }

  // Reads a scalar when the key is present (false when absent or bad).
  template <typename T>
  bool Read(const YAML::Node& map, const char* key, const std::string& where, T* out) {
    if (!map.IsMap()) return false;
    const YAML::Node node = map[key];
    if (!node.IsDefined() || node.IsNull()) return false;
    return Convert(node, Join(where, key), out);
  }

  template <typename T>
  bool Require(const YAML::Node& map, const char* key, const std::string& where, T* out) {
    if (!map.IsMap() || !map[key].IsDefined() || map[key].IsNull()) {
      Problem(map, "missing key '" + Join(where, key) + "'");
      return false;
    }
    return Read(map, key, where, out);
  }

  // A finite double in [lo, hi].
  bool ReadNumber(const YAML::Node& map, const char* key, const std::string& where, double* out,
                  double lo, double hi, bool required = false) {
    double value = 0.0;
    const bool present = required ? Require(map, key, where, &value) : Read(map, key, where, &value);
    if (!present) return false;
    if (!(value >= lo && value <= hi)) {
      std::ostringstream s;
      s << "'" << Join(where, key) << "' = " << value << " is outside [" << lo << ", " << hi << "]";
      Problem(map[key], s.str());
      return false;
    }
    *out = value;
    return true;
  }

  bool ReadInt(const YAML::Node& map, const char* key, const std::string& where, int64_t* out,
               int64_t lo, int64_t hi, bool required = false) {
    int64_t value = 0;
    const bool present = required ? Require(map, key, where, &value) : Read(map, key, where, &value);
    if (!present) return false;
    if (value < lo || value > hi) {
      Problem(map[key], "'" + Join(where, key) + "' = " + std::to_string(value) + " is outside [" +
                            std::to_string(lo) + ", " + std::to_string(hi) + "]");
      return false;
    }
    *out = value;
    return true;
  }

  // A sequence of exactly n finite numbers (n < 0: any length >= 1).
  bool ReadVector(const YAML::Node& map, const char* key, const std::string& where, int n,
                  Eigen::VectorXd* out, bool required = false) {
    if (!map.IsMap()) return false;
    const YAML::Node node = map[key];
    if (!node.IsDefined() || node.IsNull()) {
      if (required) Problem(map, "missing key '" + Join(where, key) + "'");
      return false;
    }
    return ConvertVector(node, Join(where, key), n, out);
  }

  bool ConvertVector(const YAML::Node& node, const std::string& name, int n, Eigen::VectorXd* out) {
    if (!node.IsSequence() || (n >= 0 && static_cast<int>(node.size()) != n) ||
        (n < 0 && node.size() == 0)) {
      Problem(node, "'" + name + "' must be a list of " +
                        (n >= 0 ? std::to_string(n) : std::string("one or more")) + " numbers");
      return false;
    }
    Eigen::VectorXd v(static_cast<Eigen::Index>(node.size()));
    bool ok = true;
    for (size_t i = 0; i < node.size(); ++i) {
      double x = 0.0;
      if (!Convert(node[i], name + "[" + std::to_string(i) + "]", &x)) {
        ok = false;
      } else {
        v[static_cast<Eigen::Index>(i)] = x;
      }
    }
    if (ok) *out = v;
    return ok;
  }

  // A pose map {translation_m: [x, y, z], rpy_deg: [r, p, y] | quaternion_wxyz: [w, x, y, z]}.
  bool ReadPose(const YAML::Node& map, const char* key, const std::string& where,
                Eigen::Isometry3d* out, bool required = false) {
    const YAML::Node node = Section(map, key, where, required);
    if (!node.IsDefined()) return false;
    const std::string name = Join(where, key);
    CheckKeys(node, name, {"translation_m", "rpy_deg", "quaternion_wxyz"});
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    Eigen::VectorXd t;
    bool ok = true;
    if (ReadVector(node, "translation_m", name, 3, &t)) {
      T.translation() = t;
    } else if (node["translation_m"].IsDefined()) {
      ok = false;
    }
    const bool has_rpy = node["rpy_deg"].IsDefined();
    const bool has_quaternion = node["quaternion_wxyz"].IsDefined();
    if (has_rpy && has_quaternion) {
      Problem(node, "'" + name + "' has both rpy_deg and quaternion_wxyz; give one");
      return false;
    }
    Eigen::VectorXd r;
    if (has_rpy) {
      if (!ReadVector(node, "rpy_deg", name, 3, &r)) return false;
      T.linear() = RpyToRotation(r * kDegToRad);
    } else if (has_quaternion) {
      if (!ReadVector(node, "quaternion_wxyz", name, 4, &r)) return false;
      const double norm = r.norm();
      if (std::abs(norm - 1.0) > 1e-3) {
        Problem(node["quaternion_wxyz"], "'" + name + ".quaternion_wxyz' has norm " +
                                             std::to_string(norm) + " (must be 1 within 1e-3)");
        return false;
      }
      T.linear() = Eigen::Quaterniond(r[0], r[1], r[2], r[3]).normalized().toRotationMatrix();
    }
    if (ok) *out = T;
    return ok;
  }

  // One of `names` (the index of the match).
  bool ReadChoice(const YAML::Node& map, const char* key, const std::string& where,
                  const std::vector<std::string>& names, int* out) {
    std::string value;
    if (!Read(map, key, where, &value)) return false;
    for (size_t i = 0; i < names.size(); ++i) {
      if (value == names[i]) {
        *out = static_cast<int>(i);
        return true;
      }
    }
    std::string list;
    for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
    Problem(map[key], "'" + Join(where, key) + "' = '" + value + "' is not one of: " + list);
    return false;
  }

  static std::string Join(const std::string& where, const std::string& key) {
    return where.empty() ? key : where + "." + key;
  }

  // Roll about x, then pitch about y, then yaw about z, all about fixed axes (URDF's rpy).
  static Eigen::Matrix3d RpyToRotation(const Eigen::Vector3d& rpy) {
    return (Eigen::AngleAxisd(rpy[2], Eigen::Vector3d::UnitZ()) *
            Eigen::AngleAxisd(rpy[1], Eigen::Vector3d::UnitY()) *
            Eigen::AngleAxisd(rpy[0], Eigen::Vector3d::UnitX()))
        .toRotationMatrix();
  }

 private:

  template <typename T>
  bool Convert(const YAML::Node& node, const std::string& name, T* out) {
    if (!node.IsScalar()) {
      Problem(node, "'" + name + "' must be " + Article<T>() + TypeName<T>());
      return false;
    }
    try {
      const T value = node.as<T>();
      if constexpr (std::is_floating_point_v<T>) {
        if (!std::isfinite(value)) {
          Problem(node, "'" + name + "' = " + node.Scalar() + " is not a finite number");
          return false;
        }
      }
      *out = value;
      return true;
    } catch (const YAML::Exception&) {
      Problem(node, "'" + name + "' = '" + node.Scalar() + "' is not " + Article<T>() + TypeName<T>());
      return false;
    }
  }

  template <typename T>
  static const char* TypeName() {
    if constexpr (std::is_same_v<T, std::string>) return "string";
    if constexpr (std::is_same_v<T, bool>) return "boolean";
    if constexpr (std::is_integral_v<T>) return "integer";
    return "number";
  }
  template <typename T>
  static const char* Article() {
    return std::is_integral_v<T> && !std::is_same_v<T, bool> ? "an " : "a ";
  }

  std::string path_;
  std::vector<InputProblem> problems_;
};

constexpr double kInf = std::numeric_limits<double>::infinity();

void ReadRobot(YamlReader& y, const YAML::Node& root, const std::filesystem::path& folder,
               RobotConfig* robot) {
  const YAML::Node node = y.Section(root, "robot", "", true);
  if (!node.IsDefined()) return;
  y.CheckKeys(node, "robot", {"dh", "urdf", "tool"});
  y.ReadPose(node, "tool", "robot", &robot->T_flange_tool);
  const bool has_dh = node["dh"].IsDefined();
  const bool has_urdf = node["urdf"].IsDefined();
  if (has_dh == has_urdf) {
    y.Problem(node, "'robot' needs exactly one of 'dh' and 'urdf'");
    return;
  }
  if (has_urdf) {
    robot->source = RobotConfig::Source::kUrdf;
    const YAML::Node urdf = y.Section(node, "urdf", "robot", true);
    if (!urdf.IsDefined()) return;
    y.CheckKeys(urdf, "robot.urdf", {"file", "base_link", "tip_link"});
    std::string file;
    if (y.Require(urdf, "file", "robot.urdf", &file)) {
      const std::filesystem::path p(file);
      robot->urdf_path = p.is_absolute() ? p.string() : (folder / p).lexically_normal().string();
    }
    y.Require(urdf, "base_link", "robot.urdf", &robot->base_link);
    y.Require(urdf, "tip_link", "robot.urdf", &robot->tip_link);
    return;
  }
  robot->source = RobotConfig::Source::kDh;
  const YAML::Node dh = y.Section(node, "dh", "robot", true);
  if (!dh.IsDefined()) return;
  y.CheckKeys(dh, "robot.dh", {"convention", "base", "flange", "joints"});
  int convention = 0;
  if (y.ReadChoice(dh, "convention", "robot.dh", {"standard", "modified"}, &convention)) {
    robot->dh.convention = convention == 0 ? robot::DhConvention::kStandard
                                           : robot::DhConvention::kModified;
  } else if (!dh["convention"].IsDefined()) {
    y.Problem(dh, "missing key 'robot.dh.convention' (standard or modified)");
  }
  y.ReadPose(dh, "base", "robot.dh", &robot->dh.T_base_link0);
  y.ReadPose(dh, "flange", "robot.dh", &robot->dh.T_last_flange);
  const YAML::Node joints = dh["joints"];
  if (!joints.IsDefined() || !joints.IsSequence() || joints.size() == 0) {
    y.Problem(joints.IsDefined() ? joints : dh, "'robot.dh.joints' must be a non-empty list");
    return;
  }
  for (size_t i = 0; i < joints.size(); ++i) {
    const YAML::Node j = joints[i];
    const std::string where = "robot.dh.joints[" + std::to_string(i) + "]";
    if (!j.IsMap()) {
      y.Problem(j, "'" + where + "' must be a map");
      continue;
    }
    y.CheckKeys(j, where, {"name", "type", "a_m", "alpha_deg", "d_m", "theta_deg",
                           "lower", "upper"});
    robot::DhJoint joint;
    y.Require(j, "name", where, &joint.name);
    int type = 0;
    if (y.ReadChoice(j, "type", where, {"revolute", "prismatic"}, &type)) {
      joint.type = type == 0 ? robot::JointType::kRevolute : robot::JointType::kPrismatic;
    }
    double alpha_deg = 0.0;
    double theta_deg = 0.0;
    y.ReadNumber(j, "a_m", where, &joint.a_m, -100.0, 100.0);
    y.ReadNumber(j, "alpha_deg", where, &alpha_deg, -360.0, 360.0);
    y.ReadNumber(j, "d_m", where, &joint.d_m, -100.0, 100.0);
    y.ReadNumber(j, "theta_deg", where, &theta_deg, -360.0, 360.0);
    joint.alpha_rad = alpha_deg * kDegToRad;
    joint.theta_rad = theta_deg * kDegToRad;
    // Limits are in the joint's unit: degrees for revolute joints, metres for prismatic ones.
    const double unit = joint.type == robot::JointType::kRevolute ? kDegToRad : 1.0;
    double lower = -kInf;
    double upper = kInf;
    if (y.ReadNumber(j, "lower", where, &lower, -1e6, 1e6)) joint.lower = lower * unit;
    if (y.ReadNumber(j, "upper", where, &upper, -1e6, 1e6)) joint.upper = upper * unit;
    if (joint.lower > joint.upper) {
      y.Problem(j, "'" + where + "': lower limit above upper limit");
    }
    robot->dh.joints.push_back(joint);
  }
}

void ReadJointStream(YamlReader& y, const YAML::Node& root, JointStreamConfig* js) {
  const YAML::Node node = y.Section(root, "joint_states", "", false);
  if (!node.IsDefined()) return;
  const std::string w = "joint_states";
  y.CheckKeys(node, w, {"channel", "rate_hz", "encoder_noise_rad"});
  y.Read(node, "channel", w, &js->channel);
  y.ReadNumber(node, "rate_hz", w, &js->rate_hz, 1.0, 10000.0);
  y.ReadNumber(node, "encoder_noise_rad", w, &js->encoder_noise_rad, 0.0, 0.1);
}

void ReadCamera(YamlReader& y, const YAML::Node& root, CameraStreamConfig* cam) {
  const YAML::Node node = y.Section(root, "camera", "", true);
  if (!node.IsDefined()) return;
  const std::string w = "camera";
  y.CheckKeys(node, w, {"width", "height", "fx", "fy", "cx", "cy", "distortion", "frame_rate_hz",
                        "channel", "format", "jpeg_quality", "clock_offset_us", "exposure_gain",
                        "exposure_noise", "noise_sigma", "blur_sigma_px", "supersampling",
                        "drop_probability"});
  vision::CameraModel& m = cam->model;
  int64_t width = m.width;
  int64_t height = m.height;
  if (y.ReadInt(node, "width", w, &width, 16, 8192)) m.width = static_cast<int>(width);
  if (y.ReadInt(node, "height", w, &height, 16, 8192)) m.height = static_cast<int>(height);
  y.ReadNumber(node, "fx", w, &m.fx, 1.0, 1e5, true);
  y.ReadNumber(node, "fy", w, &m.fy, 1.0, 1e5, true);
  y.ReadNumber(node, "cx", w, &m.cx, -1e4, 1e4, true);
  y.ReadNumber(node, "cy", w, &m.cy, -1e4, 1e4, true);
  Eigen::VectorXd d;
  if (y.ReadVector(node, "distortion", w, 5, &d)) m.distortion = d;
  y.ReadNumber(node, "frame_rate_hz", w, &cam->frame_rate_hz, 0.1, 1000.0);
  y.Read(node, "channel", w, &cam->channel);
  int format = 0;
  if (y.ReadChoice(node, "format", w, {"gray", "rgb", "bgr", "mjpeg"}, &format)) {
    const vision::PixelFormat formats[] = {vision::PixelFormat::kGray, vision::PixelFormat::kRgb,
                                           vision::PixelFormat::kBgr, vision::PixelFormat::kMjpeg};
    cam->format = formats[format];
  }
  int64_t quality = cam->jpeg_quality;
  if (y.ReadInt(node, "jpeg_quality", w, &quality, 1, 100)) cam->jpeg_quality = static_cast<int>(quality);
  y.ReadInt(node, "clock_offset_us", w, &cam->clock_offset_us, -60'000'000, 60'000'000);
  y.ReadNumber(node, "exposure_gain", w, &cam->render.exposure_gain, 0.01, 100.0);
  y.ReadNumber(node, "exposure_noise", w, &cam->exposure_noise, 0.0, 1.0);
  y.ReadNumber(node, "noise_sigma", w, &cam->render.noise_sigma, 0.0, 100.0);
  y.ReadNumber(node, "blur_sigma_px", w, &cam->render.blur_sigma_px, 0.0, 20.0);
  int64_t ss = cam->render.supersampling;
  if (y.ReadInt(node, "supersampling", w, &ss, 1, 8)) cam->render.supersampling = static_cast<int>(ss);
  y.ReadNumber(node, "drop_probability", w, &cam->drop_probability, 0.0, 0.99);
}

// The board of an apriltag_boards entry or of a board file: family, margin_m and tags (the
// caller checks which keys the map may have).
void ReadAprilTagBoard(YamlReader& y, const YAML::Node& e, const std::string& where,
                       vision::AprilTagBoard* board) {
  int family = 0;
  if (y.ReadChoice(e, "family", where, {"tag36h11"}, &family)) {
    board->family = vision::AprilTagFamily::kTag36h11;
  }
  y.ReadNumber(e, "margin_m", where, &board->margin_m, 0.0, 10.0);
  const YAML::Node tags = e["tags"];
  if (!tags.IsDefined() || !tags.IsSequence() || tags.size() == 0) {
    y.Problem(tags.IsDefined() ? tags : e,
              "'" + YamlReader::Join(where, "tags") + "' must be a non-empty list");
    return;
  }
  bool tags_ok = true;
  for (size_t i = 0; i < tags.size(); ++i) {
    const YAML::Node t = tags[i];
    const std::string tw = YamlReader::Join(where, "tags") + "[" + std::to_string(i) + "]";
    if (!t.IsMap()) {
      y.Problem(t, "'" + tw + "' must be a map");
      tags_ok = false;
      continue;
    }
    const size_t before = y.problems().size();
    y.CheckKeys(t, tw, {"id", "size_m", "position_m", "rpy_deg"});
    vision::AprilTagBoardTag tag;
    int64_t id = 0;
    if (y.ReadInt(t, "id", tw, &id, 0, vision::kAprilTag36h11Tags - 1, true)) {
      tag.id = static_cast<int>(id);
    }
    y.ReadNumber(t, "size_m", tw, &tag.size_m, 1e-3, 2.0, true);
    Eigen::VectorXd v;
    if (y.ReadVector(t, "position_m", tw, 3, &v)) tag.T_board_tag.translation() = v;
    if (y.ReadVector(t, "rpy_deg", tw, 3, &v)) {
      tag.T_board_tag.linear() = YamlReader::RpyToRotation(v * kDegToRad);
    }
    tags_ok = tags_ok && y.problems().size() == before;
    board->tags.push_back(tag);
  }
  if (tags_ok) {
    try {
      board->Validate();
    } catch (const std::invalid_argument& error) {
      y.Problem(e, "'" + (where.empty() ? std::string("board") : where) + "': " + error.what());
    }
  }
}

void ReadScene(YamlReader& y, const YAML::Node& root, SceneConfig* scene) {
  const YAML::Node node = y.Section(root, "scene", "", true);
  if (!node.IsDefined()) return;
  const std::string w = "scene";
  y.CheckKeys(node, w, {"pose", "view_distance_m", "background", "chessboards", "apriltags",
                        "apriltag_boards", "boxes", "planes"});
  scene->has_pose = y.ReadPose(node, "pose", w, &scene->T_hand_ref);
  y.ReadNumber(node, "view_distance_m", w, &scene->view_distance_m, 0.05, 20.0);
  int64_t background = scene->background;
  if (y.ReadInt(node, "background", w, &background, 0, 255)) scene->background = static_cast<int>(background);

  // Each list entry is a map; `read` fills one element from it.
  auto each = [&](const char* key, auto read) {
    const YAML::Node list = node[key];
    if (!list.IsDefined() || list.IsNull()) return;
    if (!list.IsSequence()) {
      y.Problem(list, "'scene." + std::string(key) + "' must be a list");
      return;
    }
    for (size_t i = 0; i < list.size(); ++i) {
      const std::string where = "scene." + std::string(key) + "[" + std::to_string(i) + "]";
      if (!list[i].IsMap()) {
        y.Problem(list[i], "'" + where + "' must be a map");
        continue;
      }
      read(list[i], where);
    }
  };
  each("chessboards", [&](const YAML::Node& e, const std::string& where) {
    y.CheckKeys(e, where, {"inner_cols", "inner_rows", "square_m", "margin_squares", "pose"});
    ChessboardPlacement c;
    int64_t cols = 0;
    int64_t rows = 0;
    if (y.ReadInt(e, "inner_cols", where, &cols, 2, 100, true)) c.target.inner_cols = static_cast<int>(cols);
    if (y.ReadInt(e, "inner_rows", where, &rows, 2, 100, true)) c.target.inner_rows = static_cast<int>(rows);
    y.ReadNumber(e, "square_m", where, &c.target.square_m, 1e-3, 1.0, true);
    y.ReadNumber(e, "margin_squares", where, &c.target.margin_squares, 0.0, 10.0);
    y.ReadPose(e, "pose", where, &c.T_ref_target);
    try {
      c.target.Validate();
    } catch (const std::invalid_argument& error) {
      y.Problem(e, "'" + where + "': " + error.what());
    }
    scene->chessboards.push_back(c);
  });
  each("apriltags", [&](const YAML::Node& e, const std::string& where) {
    y.CheckKeys(e, where, {"id", "size_m", "pose"});
    AprilTagPlacement a;
    int64_t id = 0;
    if (y.ReadInt(e, "id", where, &id, 0, 586, true)) a.target.id = static_cast<int>(id);
    y.ReadNumber(e, "size_m", where, &a.target.size_m, 1e-3, 2.0, true);
    y.ReadPose(e, "pose", where, &a.T_ref_target);
    scene->apriltags.push_back(a);
  });
  each("apriltag_boards", [&](const YAML::Node& e, const std::string& where) {
    y.CheckKeys(e, where, {"family", "margin_m", "tags", "pose"});
    AprilTagBoardPlacement b;
    ReadAprilTagBoard(y, e, where, &b.board);
    y.ReadPose(e, "pose", where, &b.T_ref_board);
    scene->apriltag_boards.push_back(b);
  });
  auto object = [&](bool is_box) {
    return [&, is_box](const YAML::Node& e, const std::string& where) {
      y.CheckKeys(e, where, {"size_m", "pose", "texture_seed"});
      TexturedObject o;
      o.is_box = is_box;
      Eigen::VectorXd size;
      if (y.ReadVector(e, "size_m", where, is_box ? 3 : 2, &size, true)) {
        if ((size.array() <= 0.0).any()) {
          y.Problem(e["size_m"], "'" + where + ".size_m' must be positive");
        }
        o.size_m.head(size.size()) = size;
      }
      y.ReadPose(e, "pose", where, &o.T_ref_object);
      int64_t seed = 0;
      if (y.ReadInt(e, "texture_seed", where, &seed, 0, std::numeric_limits<int64_t>::max())) {
        o.texture_seed = static_cast<uint64_t>(seed);
      }
      scene->objects.push_back(o);
    };
  };
  each("boxes", object(true));
  each("planes", object(false));
  if (scene->chessboards.empty() && scene->apriltags.empty() && scene->apriltag_boards.empty() &&
      scene->objects.empty()) {
    y.Problem(node, "'scene' has nothing to see: give chessboards, apriltags, apriltag_boards, "
                    "boxes or planes");
  }
}

// daemon.KEY, an int that may not exceed daemon.CAP_KEY (read before it, `cap`): given, a
// larger one is a problem; by default it follows a smaller cap down.
void ReadIntAtMost(YamlReader& y, const YAML::Node& node, const char* key, const std::string& where, int64_t lo,
                   int64_t hi, const char* cap_key, int cap, int* out) {
  int64_t v = 0;
  if (!y.ReadInt(node, key, where, &v, lo, hi)) {
    *out = std::min(*out, cap);
  } else if ((*out = static_cast<int>(v)) > cap) {
    y.Problem(node[key], std::string("'daemon.") + key + "' (" + std::to_string(*out) + ") must not exceed 'daemon." +
                             cap_key + "' (" + std::to_string(cap) + ")");
  }
}

void ReadDaemon(YamlReader& y, const YAML::Node& root, const std::filesystem::path& folder,
                DaemonSettings* d) {
  const YAML::Node node = y.Section(root, "daemon", "", false);
  if (!node.IsDefined()) return;
  const std::string w = "daemon";
  y.CheckKeys(node, w, {"estimate_channel", "conditioning_channel", "status_channel",
                        "command_channel", "state_dir", "status_rate_hz", "save_every",
                        "log_level", "time_offset_s", "max_stamp_ahead_s", "input_timeout_s",
                        "still_window_s", "still_tolerance_rad",
                        "settle_s", "min_rotation_deg", "min_translation_m", "max_pending_frames",
                        "track_target", "target_still_px", "redetect_every_frames",
                        "track_window_px", "track_pyramid_levels", "track_min_points_fraction",
                        "joint_state_queue", "image_queue", "image_source",
                        "max_reprojection_px", "screening", "estimate_noise",
                        "max_rotation_sigma_deg", "max_translation_sigma_rel", "degraded_after",
                        "auto_restart", "max_stations", "advice_max_angle_deg", "mode",
                        "points_max", "points_min", "points_window_px", "points_coarse_window_px",
                        "points_min_corner_strength", "points_max_parallax_px", "keyframe_rotation_deg",
                        "keyframe_translation_m", "reconstruction_window", "refinement_interval_s",
                        "background_cpu_fraction", "targetless_min_stations"});
  for (const auto& [key, out] : {std::pair<const char*, std::string*>{"estimate_channel", &d->estimate_channel},
                                 {"conditioning_channel", &d->conditioning_channel},
                                 {"status_channel", &d->status_channel},
                                 {"command_channel", &d->command_channel}}) {
    if (y.Read(node, key, w, out) && out->empty()) {
      y.Problem(node[key], "'daemon." + std::string(key) + "' must not be empty");
    }
  }
  if (y.Read(node, "state_dir", w, &d->state_dir) && d->state_dir.empty()) {
    y.Problem(node["state_dir"], "'daemon.state_dir' must not be empty");
  }
  y.ReadNumber(node, "status_rate_hz", w, &d->status_rate_hz, 0.01, 100.0);
  int64_t v = 0;
  if (y.ReadInt(node, "save_every", w, &v, 1, 1000000)) d->save_every = static_cast<int>(v);
  int level = 0;
  const std::vector<std::string> levels = {"error", "warning", "info", "debug"};
  if (y.ReadChoice(node, "log_level", w, levels, &level)) d->log_level = levels[static_cast<size_t>(level)];
  y.ReadNumber(node, "time_offset_s", w, &d->time_offset_s, -3600.0, 3600.0);
  y.ReadNumber(node, "max_stamp_ahead_s", w, &d->max_stamp_ahead_s, 1e-3, 3600.0);
  y.ReadNumber(node, "input_timeout_s", w, &d->input_timeout_s, 0.01, 3600.0);
  y.ReadNumber(node, "still_window_s", w, &d->still_window_s, 1e-3, 10.0);
  y.ReadNumber(node, "still_tolerance_rad", w, &d->still_tolerance_rad, 1e-9, 1.0);
  y.ReadNumber(node, "settle_s", w, &d->settle_s, 0.0, 60.0);
  y.ReadNumber(node, "min_rotation_deg", w, &d->min_rotation_deg, 0.0, 180.0);
  y.ReadNumber(node, "min_translation_m", w, &d->min_translation_m, 0.0, 100.0);
  if (y.ReadInt(node, "max_pending_frames", w, &v, 1, 10000)) d->max_pending_frames = static_cast<int>(v);
  y.Read(node, "track_target", w, &d->track_target);
  y.ReadNumber(node, "target_still_px", w, &d->target_still_px, 1e-3, 100.0);
  if (y.ReadInt(node, "redetect_every_frames", w, &v, 1, 10000)) d->redetect_every_frames = static_cast<int>(v);
  if (y.ReadInt(node, "track_window_px", w, &v, 3, 101)) d->track_window_px = static_cast<int>(v);
  if (y.ReadInt(node, "track_pyramid_levels", w, &v, 0, 8)) d->track_pyramid_levels = static_cast<int>(v);
  y.ReadNumber(node, "track_min_points_fraction", w, &d->track_min_points_fraction, 0.01, 1.0);
  if (y.ReadInt(node, "joint_state_queue", w, &v, 1, 1000000)) d->joint_state_queue = static_cast<int>(v);
  if (y.ReadInt(node, "image_queue", w, &v, 1, 10000)) d->image_queue = static_cast<int>(v);
  if (y.Read(node, "image_source", w, &d->image_source) && d->image_source != "lcm") {
    // video:FILE (relative to this file's folder) or v4l2:DEVICE.
    const size_t colon = d->image_source.find(':');
    const std::string kind = colon == std::string::npos ? "" : d->image_source.substr(0, colon);
    const std::string where = colon == std::string::npos ? "" : d->image_source.substr(colon + 1);
    if ((kind != "video" && kind != "v4l2") || where.empty()) {
      y.Problem(node["image_source"], "'daemon.image_source' is '" + d->image_source +
                                          "': use lcm, video:FILE or v4l2:DEVICE");
    } else if (kind == "video" && !std::filesystem::path(where).is_absolute()) {
      d->image_source = "video:" + (folder / where).lexically_normal().string();
    }
  }
  y.ReadNumber(node, "max_reprojection_px", w, &d->max_reprojection_px, 1e-3, 100.0);
  y.Read(node, "screening", w, &d->screening);
  y.Read(node, "estimate_noise", w, &d->estimate_noise);
  y.ReadNumber(node, "max_rotation_sigma_deg", w, &d->max_rotation_sigma_deg, 1e-6, 180.0);
  y.ReadNumber(node, "max_translation_sigma_rel", w, &d->max_translation_sigma_rel, 1e-9, 10.0);
  if (y.ReadInt(node, "degraded_after", w, &v, 1, 1000)) d->degraded_after = static_cast<int>(v);
  y.Read(node, "auto_restart", w, &d->auto_restart);
  if (y.ReadInt(node, "max_stations", w, &v, 3, 100000)) d->max_stations = static_cast<int>(v);
  ReadIntAtMost(y, node, "targetless_min_stations", w, 0, 100000, "max_stations", d->max_stations,
                &d->targetless_min_stations);
  y.ReadNumber(node, "advice_max_angle_deg", w, &d->advice_max_angle_deg, 1.0, 90.0);
  const std::vector<std::string> modes = {"auto", "target", "targetless"};
  int mode = 0;
  if (y.ReadChoice(node, "mode", w, modes, &mode)) d->mode = modes[static_cast<size_t>(mode)];
  if (y.ReadInt(node, "points_max", w, &v, 10, 10000)) d->points_max = static_cast<int>(v);
  if (y.ReadInt(node, "points_min", w, &v, 0, 10000)) d->points_min = static_cast<int>(v);
  if (d->points_min > d->points_max) {
    y.Problem(node["points_min"], "'daemon.points_min' (" + std::to_string(d->points_min) +
                                      ") must not exceed 'daemon.points_max' (" +
                                      std::to_string(d->points_max) + ")");
  }
  if (y.ReadInt(node, "points_window_px", w, &v, 3, 101)) d->points_window_px = static_cast<int>(v);
  ReadIntAtMost(y, node, "points_coarse_window_px", w, 3, 101, "points_window_px", d->points_window_px,
                &d->points_coarse_window_px);
  y.ReadNumber(node, "points_min_corner_strength", w, &d->points_min_corner_strength, 0.0, 1e6);
  y.ReadNumber(node, "points_max_parallax_px", w, &d->points_max_parallax_px, 0.0, 100.0);
  y.ReadNumber(node, "keyframe_rotation_deg", w, &d->keyframe_rotation_deg, 0.0, 180.0);
  y.ReadNumber(node, "keyframe_translation_m", w, &d->keyframe_translation_m, 0.0, 100.0);
  if (y.ReadInt(node, "reconstruction_window", w, &v, 2, 1000)) d->reconstruction_window = static_cast<int>(v);
  y.ReadNumber(node, "refinement_interval_s", w, &d->refinement_interval_s, 0.0, 3600.0);
  y.ReadNumber(node, "background_cpu_fraction", w, &d->background_cpu_fraction, 0.01, 1.0);
}

void ReadTrajectory(YamlReader& y, const YAML::Node& root, bool required, TrajectoryConfig* traj) {
  const YAML::Node node = y.Section(root, "trajectory", "", required);
  if (!node.IsDefined()) return;
  const std::string w = "trajectory";
  y.CheckKeys(node, w, {"profile", "home_deg", "home", "preset", "stations", "move_s", "dwell_s",
                        "max_angle_deg", "max_translation_m", "axis", "waypoints"});
  int profile = 0;
  if (y.ReadChoice(node, "profile", w, {"quintic", "continuous"}, &profile)) {
    traj->profile = profile == 0 ? robot::TrajectoryProfile::kQuintic
                                 : robot::TrajectoryProfile::kContinuous;
  }
  const bool has_deg = node["home_deg"].IsDefined();
  const bool has_raw = node["home"].IsDefined();
  if (has_deg == has_raw) {
    y.Problem(node, "'trajectory' needs exactly one of 'home_deg' (revolute joints in degrees) "
                    "and 'home' (radians / metres)");
  } else {
    // Units are resolved against the robot's joint types later (ResolveTrajectory).
    traj->home_source.degrees = has_deg;
    traj->home_source.line = y.LineOf(node[has_deg ? "home_deg" : "home"]);
    y.ReadVector(node, has_deg ? "home_deg" : "home", w, -1, &traj->home);
  }
  int preset = static_cast<int>(traj->preset);
  if (y.ReadChoice(node, "preset", w, {"none", "general", "pure_translation", "pure_rotation",
                                       "single_axis", "calibration_routine"}, &preset)) {
    traj->preset = static_cast<MotionPreset>(preset);
  }
  int64_t stations = traj->stations;
  if (y.ReadInt(node, "stations", w, &stations, 2, 1000)) traj->stations = static_cast<int>(stations);
  y.ReadNumber(node, "move_s", w, &traj->move_s, 0.05, 600.0);
  y.ReadNumber(node, "dwell_s", w, &traj->dwell_s, 0.0, 600.0);
  y.ReadNumber(node, "max_angle_deg", w, &traj->max_angle_deg, 0.0, 90.0);
  y.ReadNumber(node, "max_translation_m", w, &traj->max_translation_m, 0.0, 2.0);
  Eigen::VectorXd axis;
  if (y.ReadVector(node, "axis", w, 3, &axis)) {
    if (!(axis.norm() >= 1e-9 && std::isfinite(axis.norm()))) {
      y.Problem(node["axis"], "'trajectory.axis' must be a non-zero finite direction");
    } else {
      traj->axis = axis.normalized();
    }
  }
  const YAML::Node waypoints = node["waypoints"];
  if (traj->preset == MotionPreset::kNone) {
    if (!waypoints.IsDefined() || !waypoints.IsSequence() || waypoints.size() == 0) {
      y.Problem(waypoints.IsDefined() ? waypoints : node,
                "'trajectory.waypoints' must be a non-empty list when preset is none");
      return;
    }
    for (size_t i = 0; i < waypoints.size(); ++i) {
      const YAML::Node e = waypoints[i];
      const std::string where = "trajectory.waypoints[" + std::to_string(i) + "]";
      if (!e.IsMap()) {
        y.Problem(e, "'" + where + "' must be a map");
        continue;
      }
      y.CheckKeys(e, where, {"q_deg", "q", "move_s", "dwell_s"});
      robot::JointWaypoint wp;
      // A waypoint's times default to the trajectory's.
      wp.move_s = traj->move_s;
      wp.dwell_s = traj->dwell_s;
      JointValuesSource source;
      source.line = y.LineOf(e);
      if (e["q_deg"].IsDefined() == e["q"].IsDefined()) {
        y.Problem(e, "'" + where + "' needs exactly one of 'q_deg' and 'q'");
      } else {
        source.degrees = e["q_deg"].IsDefined();
        y.ReadVector(e, source.degrees ? "q_deg" : "q", where, -1, &wp.q);
      }
      y.ReadNumber(e, "move_s", where, &wp.move_s, 0.05, 600.0);
      y.ReadNumber(e, "dwell_s", where, &wp.dwell_s, 0.0, 600.0);
      traj->waypoints.push_back(wp);
      traj->waypoint_sources.push_back(source);
    }
  } else if (waypoints.IsDefined()) {
    y.Problem(waypoints, "'trajectory.waypoints' is only used with preset none");
  }
}

}  // namespace

const char* ToString(MotionPreset preset) {
  switch (preset) {
    case MotionPreset::kNone: return "none";
    case MotionPreset::kGeneral: return "general";
    case MotionPreset::kPureTranslation: return "pure_translation";
    case MotionPreset::kPureRotation: return "pure_rotation";
    case MotionPreset::kSingleAxis: return "single_axis";
    case MotionPreset::kCalibrationRoutine: return "calibration_routine";
  }
  return "?";
}

void ResolveTrajectory(const robot::SerialChain& chain, Scenario* scenario) {
  TrajectoryConfig& traj = scenario->trajectory;
  std::vector<InputProblem> problems;
  const Eigen::Index n = chain.JointCount();
  const Eigen::VectorXd lower = chain.LowerLimits();
  const Eigen::VectorXd upper = chain.UpperLimits();
  // Converts one list in place; `what` names it in messages.
  auto resolve = [&](const std::string& what, const JointValuesSource& source,
                     Eigen::VectorXd* q) {
    if (q->size() != n) {
      problems.push_back({scenario->path, source.line,
                          "'" + what + "' has " + std::to_string(q->size()) +
                              " joints but the robot has " + std::to_string(n)});
      return;
    }
    for (Eigen::Index j = 0; j < n; ++j) {
      const bool revolute = chain.JointTypes()[static_cast<size_t>(j)] == robot::JointType::kRevolute;
      const double unit = source.degrees && revolute ? kDegToRad : 1.0;
      (*q)[j] *= unit;
      if ((*q)[j] < lower[j] || (*q)[j] > upper[j]) {
        std::ostringstream reason;
        const double shown = revolute && source.degrees ? 1.0 / kDegToRad : 1.0;
        reason << "'" << what << "' joint " << chain.JointNames()[static_cast<size_t>(j)] << " = "
               << (*q)[j] * shown << " is outside its limits [" << lower[j] * shown << ", "
               << upper[j] * shown << "]";
        problems.push_back({scenario->path, source.line, reason.str()});
      }
    }
  };
  resolve("trajectory.home", traj.home_source, &traj.home);
  for (size_t i = 0; i < traj.waypoints.size(); ++i) {
    resolve("trajectory.waypoints[" + std::to_string(i) + "]", traj.waypoint_sources.at(i),
            &traj.waypoints[i].q);
  }
  traj.home_source.degrees = false;
  for (JointValuesSource& source : traj.waypoint_sources) source.degrees = false;
  if (!problems.empty()) throw InputError(std::move(problems));
}

robot::SerialChain BuildChain(const RobotConfig& config) {
  robot::SerialChain chain =
      config.source == RobotConfig::Source::kDh
          ? robot::SerialChain::FromDh(config.dh)
          : robot::SerialChain::FromUrdfFile(config.urdf_path, config.base_link, config.tip_link);
  chain.SetTool(config.T_flange_tool);
  return chain;
}

Scenario ParseScenario(const std::string& text, const std::string& path, ScenarioUse use) {
  YamlReader y(path);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError({{path, e.mark.line >= 0 ? e.mark.line + 1 : 0, "malformed YAML: " + e.msg}});
  }
  if (!root.IsMap()) {
    throw InputError({{path, 0, "a scenario must be a YAML map (see config/scenarios/README.md)"}});
  }
  Scenario s;
  s.path = path;
  s.text = text;
  y.CheckKeys(root, "", {"seed", "setup", "hand_eye", "robot", "joint_states", "camera", "scene",
                         "trajectory", "daemon"});
  const bool synthesis = use == ScenarioUse::kSynthesis;
  int64_t seed = 1;
  if (y.ReadInt(root, "seed", "", &seed, 0, std::numeric_limits<int64_t>::max())) {
    s.seed = static_cast<uint64_t>(seed);
  }
  int setup = 0;
  if (y.ReadChoice(root, "setup", "", {"eye-in-hand", "eye-to-hand"}, &setup)) {
    s.setup = setup == 0 ? core::Setup::kEyeInHand : core::Setup::kEyeToHand;
  }
  s.has_hand_eye = synthesis || root["hand_eye"].IsDefined();
  if (s.has_hand_eye) y.ReadPose(root, "hand_eye", "", &s.X, true);
  s.has_trajectory = synthesis || root["trajectory"].IsDefined();
  const std::filesystem::path folder = std::filesystem::path(path).parent_path();
  ReadRobot(y, root, folder, &s.robot);
  ReadJointStream(y, root, &s.joint_states);
  ReadCamera(y, root, &s.camera);
  ReadScene(y, root, &s.scene);
  if (s.has_trajectory) ReadTrajectory(y, root, synthesis, &s.trajectory);
  ReadDaemon(y, root, folder, &s.daemon);
  if (!y.problems().empty()) {
    std::vector<InputProblem> problems = std::move(y.problems());
    std::stable_sort(problems.begin(), problems.end(),
                     [](const InputProblem& a, const InputProblem& b) { return a.line < b.line; });
    throw InputError(std::move(problems));
  }
  return s;
}

Scenario ReadScenarioFile(const std::string& path, ScenarioUse use) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError({{path, 0, "cannot open scenario file"}});
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError({{path, 0, "read error"}});
  return ParseScenario(text.str(), path, use);
}

vision::AprilTagBoard ReadAprilTagBoardFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError({{path, 0, "cannot open AprilTag board file"}});
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError({{path, 0, "read error"}});
  YamlReader y(path);
  YAML::Node root;
  try {
    root = YAML::Load(text.str());
  } catch (const YAML::Exception& e) {
    throw InputError({{path, e.mark.line >= 0 ? e.mark.line + 1 : 0, "malformed YAML: " + e.msg}});
  }
  if (!root.IsMap()) {
    throw InputError({{path, 0, "an AprilTag board file must be a YAML map with family, margin_m "
                                "and tags (as a scenario's scene.apriltag_boards entry)"}});
  }
  y.CheckKeys(root, "", {"family", "margin_m", "tags"});
  vision::AprilTagBoard board;
  ReadAprilTagBoard(y, root, "", &board);
  if (!y.problems().empty()) throw InputError(std::move(y.problems()));
  return board;
}

}  // namespace handeye::io
