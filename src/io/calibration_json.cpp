#include "handeye/io/calibration_json.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace handeye::io {
namespace {

using Json = nlohmann::json;
using OrderedJson = nlohmann::ordered_json;
using Status = core::HandEyeSolution::Status;

// calibration.json is written with shortest round-trip doubles, so a quaternion read back is
// unit to ~1e-16; the looser limits accept hand-edited files with a few printed digits.
constexpr double kQuaternionNormTol = 1e-3;
constexpr double kMatrixConsistencyTol = 1e-6;

// core has no ToString(Setup); these names are the schema's.
const char* SetupName(core::Setup setup) {
  return setup == core::Setup::kEyeInHand ? "eye-in-hand" : "eye-to-hand";
}
const char* XKey(core::Setup setup) {
  return setup == core::Setup::kEyeInHand ? "T_ee_cam" : "T_base_cam";
}

template <typename Derived>
OrderedJson VectorJson(const Eigen::MatrixBase<Derived>& v) {
  OrderedJson array = OrderedJson::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) array.push_back(v(i));
  return array;
}

template <typename Derived>
OrderedJson RowsJson(const Eigen::MatrixBase<Derived>& m) {
  OrderedJson rows = OrderedJson::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) rows.push_back(VectorJson(m.row(r)));
  return rows;
}

OrderedJson PoseJson(const Eigen::Isometry3d& T) {
  Eigen::Quaterniond q(T.linear());
  // q and -q are the same rotation; w >= 0 makes the file unique.
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  OrderedJson pose;
  pose["translation"] = VectorJson(T.translation());
  pose["quaternion_xyzw"] = VectorJson(q.coeffs());  // Eigen stores x, y, z, w
  pose["matrix"] = RowsJson(T.matrix());
  return pose;
}

// The enumerator of type E whose name(e) is `text`, among `values`.
template <typename E, size_t N>
std::optional<E> FromName(const std::string& text, const E (&values)[N],
                          const char* (*name)(E)) {
  for (E value : values) {
    if (text == name(value)) return value;
  }
  return std::nullopt;
}

template <typename E, size_t N>
std::string NameList(const E (&values)[N], const char* (*name)(E)) {
  std::string list;
  for (E value : values) list += (list.empty() ? "\"" : ", \"") + std::string(name(value)) + "\"";
  return list;
}

const core::Setup kSetups[] = {core::Setup::kEyeInHand, core::Setup::kEyeToHand};
const Status kStatuses[] = {Status::kFull, Status::kPartial, Status::kInsufficient};
const core::TranslationObservability kTranslations[] = {core::TranslationObservability::kFull,
                                                         core::TranslationObservability::kLine,
                                                         core::TranslationObservability::kNone};
const core::MotionCase kMotionCases[] = {
    core::MotionCase::kInsufficient, core::MotionCase::kPureTranslation,
    core::MotionCase::kSingleAxis, core::MotionCase::kPureRotation, core::MotionCase::kGeneral};

// core::ToString is overloaded; these pin the overload for FromName / NameList.
const char* StatusName(Status s) { return core::ToString(s); }
const char* TranslationName(core::TranslationObservability t) { return core::ToString(t); }
const char* MotionCaseName(core::MotionCase c) { return core::ToString(c); }

enum class NullIs { kError, kNaN };

// Reads values out of a parsed document, collecting every problem with its dotted key.
class Reader {
 public:
  explicit Reader(std::string origin) : origin_(std::move(origin)) {}

  void Problem(const std::string& key, const std::string& reason, int line = 0) {
    problems_.push_back({origin_, line, key.empty() ? reason : "key \"" + key + "\": " + reason});
  }
  void ThrowIfAny() {
    if (!problems_.empty()) throw InputError(std::move(problems_));
  }

  // The member `name` of `object` (found at `key`); nullptr (and a problem) when missing.
  // Precondition: object.is_object().
  const Json* Member(const Json& object, const std::string& key, const char* name) {
    const auto it = object.find(name);
    if (it == object.end()) {
      problems_.push_back({origin_, 0, "missing key \"" + Join(key, name) + "\""});
      return nullptr;
    }
    return &*it;
  }

  // The object member `name`, or nullptr (and a problem) when missing or not an object.
  const Json* Object(const Json& object, const std::string& key, const char* name) {
    const Json* member = Member(object, key, name);
    if (member != nullptr && !member->is_object()) {
      Problem(Join(key, name), "expected an object");
      return nullptr;
    }
    return member;
  }

  bool Number(const Json& j, const std::string& key, NullIs null_is, double* out) {
    if (j.is_null() && null_is == NullIs::kNaN) {
      *out = std::numeric_limits<double>::quiet_NaN();
      return true;
    }
    if (!j.is_number()) {
      Problem(key, "expected a number, got " + Brief(j));
      return false;
    }
    *out = j.get<double>();
    return true;
  }

  // A flat array for a vector, an array of rows for a matrix.
  template <typename Derived>
  bool Matrix(const Json& j, const std::string& key, NullIs null_is,
              Eigen::MatrixBase<Derived>* out) {
    const bool is_vector = Derived::ColsAtCompileTime == 1;
    const Eigen::Index rows = out->rows();
    const Eigen::Index cols = out->cols();
    const std::string shape = is_vector ? "an array of " + std::to_string(rows) + " numbers"
                                        : "an array of " + std::to_string(rows) + " rows of " +
                                              std::to_string(cols) + " numbers";
    if (!j.is_array() || static_cast<Eigen::Index>(j.size()) != rows) {
      Problem(key, "expected " + shape + ", got " + Brief(j));
      return false;
    }
    bool ok = true;
    for (Eigen::Index r = 0; r < rows; ++r) {
      const Json& row = j[static_cast<size_t>(r)];
      const std::string row_key = key + "[" + std::to_string(r) + "]";
      if (is_vector) {
        ok = Number(row, row_key, null_is, &out->coeffRef(r, 0)) && ok;
        continue;
      }
      if (!row.is_array() || static_cast<Eigen::Index>(row.size()) != cols) {
        Problem(row_key, "expected a row of " + std::to_string(cols) + " numbers, got " +
                             Brief(row));
        ok = false;
        continue;
      }
      for (Eigen::Index c = 0; c < cols; ++c) {
        ok = Number(row[static_cast<size_t>(c)], row_key + "[" + std::to_string(c) + "]",
                    null_is, &out->coeffRef(r, c)) &&
             ok;
      }
    }
    return ok;
  }

  bool Bool(const Json& j, const std::string& key, bool* out) {
    if (!j.is_boolean()) {
      Problem(key, "expected true or false, got " + Brief(j));
      return false;
    }
    *out = j.get<bool>();
    return true;
  }

  bool String(const Json& j, const std::string& key, std::string* out) {
    if (!j.is_string()) {
      Problem(key, "expected a string, got " + Brief(j));
      return false;
    }
    *out = j.get<std::string>();
    return true;
  }

  bool Count(const Json& j, const std::string& key, int64_t* out) {
    if (!j.is_number_integer() || (j.is_number_unsigned() && j.get<uint64_t>() > INT64_MAX) ||
        j.get<int64_t>() < 0) {
      Problem(key, "expected a non-negative integer, got " + Brief(j));
      return false;
    }
    *out = j.get<int64_t>();
    return true;
  }

  template <typename E, size_t N>
  bool Enum(const Json& j, const std::string& key, const E (&values)[N], const char* (*name)(E),
            E* out) {
    std::string text;
    if (!String(j, key, &text)) return false;
    const std::optional<E> value = FromName(text, values, name);
    if (!value) {
      Problem(key, "expected one of " + NameList(values, name) + ", got \"" + text + "\"");
      return false;
    }
    *out = *value;
    return true;
  }

  static std::string Join(const std::string& key, const char* name) {
    return key.empty() ? std::string(name) : key + "." + name;
  }

 private:
  // A short rendering of a value for messages: long arrays and objects are elided.
  static std::string Brief(const Json& j) {
    if (j.is_array()) return "an array of " + std::to_string(j.size());
    if (j.is_object()) return "an object";
    std::string text = j.dump();
    if (text.size() > 40) text = text.substr(0, 37) + "...";
    return text;
  }

  std::string origin_;
  std::vector<InputProblem> problems_;
};

// 1-based line of a byte offset into `text`.
int LineOfOffset(const std::string& text, size_t offset) {
  offset = std::min(offset, text.size());
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(offset),
                                         '\n'));
}

void ReadPose(Reader* reader, const Json& pose, const std::string& key, Eigen::Isometry3d* X) {
  Eigen::Vector3d t;
  Eigen::Vector4d q_xyzw;
  Eigen::Matrix4d M;
  const Json* t_json = reader->Member(pose, key, "translation");
  const Json* q_json = reader->Member(pose, key, "quaternion_xyzw");
  const Json* m_json = reader->Member(pose, key, "matrix");
  bool ok = t_json != nullptr && reader->Matrix(*t_json, key + ".translation", NullIs::kError, &t);
  ok = q_json != nullptr &&
       reader->Matrix(*q_json, key + ".quaternion_xyzw", NullIs::kError, &q_xyzw) && ok;
  ok = m_json != nullptr && reader->Matrix(*m_json, key + ".matrix", NullIs::kError, &M) && ok;
  if (!ok) return;
  const double norm = q_xyzw.norm();
  if (std::abs(norm - 1.0) > kQuaternionNormTol) {
    std::ostringstream reason;
    reason << "norm " << norm << " is more than " << kQuaternionNormTol << " from 1";
    reader->Problem(key + ".quaternion_xyzw", reason.str());
    return;
  }
  const Eigen::Quaterniond q(q_xyzw(3), q_xyzw(0), q_xyzw(1), q_xyzw(2));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = t;
  const double difference = (M - T.matrix()).cwiseAbs().maxCoeff();
  if (!(difference <= kMatrixConsistencyTol)) {
    std::ostringstream reason;
    reason << "disagrees with translation and quaternion_xyzw (largest difference " << difference
           << ")";
    reader->Problem(key + ".matrix", reason.str());
    return;
  }
  *X = T;
}

void ReadObservability(Reader* reader, const Json& j, core::Observability* out) {
  const std::string key = "observability";
  if (const Json* v = reader->Member(j, key, "rotation")) {
    reader->Bool(*v, key + ".rotation", &out->rotation);
  }
  bool translation_ok = false;
  if (const Json* v = reader->Member(j, key, "translation")) {
    translation_ok = reader->Enum(*v, key + ".translation", kTranslations, TranslationName,
                                  &out->translation);
  }
  if (const Json* v = reader->Member(j, key, "free_axis")) {
    if (v->is_null()) {
      out->free_axis.setZero();
      if (translation_ok && out->translation == core::TranslationObservability::kLine) {
        reader->Problem(key + ".free_axis", "must be [x, y, z] when translation is \"line\"");
      }
    } else {
      reader->Matrix(*v, key + ".free_axis", NullIs::kError, &out->free_axis);
    }
  }
  if (const Json* v = reader->Member(j, key, "scale")) {
    reader->Bool(*v, key + ".scale", &out->scale);
  }
}

void ReadConditioning(Reader* reader, const Json& j, core::Conditioning* out,
                      core::MotionCase* motion_case) {
  const std::string key = "conditioning";
  if (const Json* v = reader->Member(j, key, "rotation_eigenvalues")) {
    reader->Matrix(*v, key + ".rotation_eigenvalues", NullIs::kNaN, &out->rotation_eigenvalues);
  }
  if (const Json* v = reader->Member(j, key, "translation_eigenvalues")) {
    reader->Matrix(*v, key + ".translation_eigenvalues", NullIs::kNaN,
                   &out->translation_eigenvalues);
  }
  const std::pair<const char*, double*> scalars[] = {
      {"rotation_gap", &out->rotation_gap},
      {"rotation_excitation_rad", &out->rotation_excitation_rad},
      {"axis_spread_rad", &out->axis_spread_rad}};
  for (const auto& [name, value] : scalars) {
    if (const Json* v = reader->Member(j, key, name)) {
      reader->Number(*v, key + "." + name, NullIs::kNaN, value);
    }
  }
  if (const Json* v = reader->Member(j, key, "unobservable")) {
    out->unobservable.clear();
    if (!v->is_array()) {
      reader->Problem(key + ".unobservable", "expected an array of 6-vectors");
    } else {
      for (size_t i = 0; i < v->size(); ++i) {
        core::Vector6d direction;
        if (reader->Matrix((*v)[i], key + ".unobservable[" + std::to_string(i) + "]",
                           NullIs::kError, &direction)) {
          out->unobservable.push_back(direction);
        }
      }
    }
  }
  if (const Json* v = reader->Member(j, key, "motion_case")) {
    reader->Enum(*v, key + ".motion_case", kMotionCases, MotionCaseName, motion_case);
  }
}

// "stations", "noise" and "time_offset": optional, checked when present.
void ReadOptionalSections(Reader* reader, const Json& doc, CalibrationReport* report) {
  if (doc.contains("stations")) {
    if (const Json* v = reader->Object(doc, "", "stations")) {
      if (const Json* n = reader->Member(*v, "stations", "total")) {
        reader->Count(*n, "stations.total", &report->stations_total);
      }
      if (const Json* n = reader->Member(*v, "stations", "used")) {
        reader->Count(*n, "stations.used", &report->stations_used);
      }
      if (const Json* list = reader->Member(*v, "stations", "rejected")) {
        if (!list->is_array()) {
          reader->Problem("stations.rejected", "expected an array, got " + list->dump());
        } else {
          for (size_t k = 0; k < list->size(); ++k) {
            const std::string key = "stations.rejected[" + std::to_string(k) + "]";
            const Json& item = (*list)[k];
            if (!item.is_object()) {
              reader->Problem(key, "expected an object, got " + item.dump());
              continue;
            }
            core::RejectedStation r;
            int64_t index = 0;
            if (const Json* x = reader->Member(item, key, "index")) reader->Count(*x, key + ".index", &index);
            r.index = static_cast<int>(index);
            if (const Json* x = reader->Member(item, key, "utime")) {
              if (x->is_number_integer()) {
                r.utime = x->get<int64_t>();
              } else {
                reader->Problem(key + ".utime", "expected an integer, got " + x->dump());
              }
            }
            if (const Json* x = reader->Member(item, key, "reason")) reader->String(*x, key + ".reason", &r.reason);
            report->stations_rejected.push_back(std::move(r));
          }
        }
      }
    }
  }
  if (doc.contains("noise") && !doc.at("noise").is_null()) {
    if (const Json* v = reader->Object(doc, "", "noise")) {
      core::PoseNoise n;
      const std::pair<const char*, double*> fields[] = {{"robot_rot_rad", &n.robot_rot_rad},
                                                        {"robot_trans", &n.robot_trans_m},
                                                        {"camera_rot_rad", &n.camera_rot_rad},
                                                        {"camera_trans", &n.camera_trans_m}};
      for (const auto& [name, out] : fields) {
        if (const Json* x = reader->Member(*v, "noise", name)) {
          reader->Number(*x, std::string("noise.") + name, NullIs::kError, out);
        }
      }
      // The image noise of stations with camera shapes; absent in files of results without.
      n.camera_pixel_sigma = 0.0;
      if (v->is_object() && v->contains("camera_pixel_sigma")) {
        reader->Number(v->at("camera_pixel_sigma"), "noise.camera_pixel_sigma", NullIs::kError,
                       &n.camera_pixel_sigma);
      }
      if (const Json* x = reader->Member(*v, "noise", "estimated")) {
        reader->Bool(*x, "noise.estimated", &report->noise_estimated);
      }
      report->noise = n;
    }
  }
  if (doc.contains("time_offset")) {
    if (const Json* v = reader->Object(doc, "", "time_offset")) {
      if (const Json* x = reader->Member(*v, "time_offset", "seconds")) {
        reader->Number(*x, "time_offset.seconds", NullIs::kError, &report->time_offset_s);
      }
      if (const Json* x = reader->Member(*v, "time_offset", "std_seconds")) {
        reader->Number(*x, "time_offset.std_seconds", NullIs::kNaN, &report->time_offset_std_s);
      }
      if (const Json* x = reader->Member(*v, "time_offset", "estimated")) {
        reader->Bool(*x, "time_offset.estimated", &report->time_offset_estimated);
      }
    }
  }
}

}  // namespace

CalibrationReport MakeCalibrationReport(const core::Calibration& calibration,
                                        const core::HandEyeSolution& solution,
                                        const std::string& method, core::Setup setup,
                                        bool known_scale, int64_t stations_total,
                                        bool noise_estimated) {
  const core::HandEyeSolution& sol = solution;
  CalibrationReport report;
  report.setup = setup;
  report.status = sol.status;
  report.message = sol.message;
  report.X = sol.X;
  if (!known_scale && !sol.scales.empty()) {
    report.scale = sol.scales.front();
    report.scales = sol.scales;
    if (sol.scale_stddevs.size() == sol.scales.size()) report.scale_stddev = sol.scale_stddevs.front();
  }
  report.observability = sol.observability;
  report.conditioning = sol.conditioning;
  report.residuals = sol.residuals;
  report.covariance = sol.covariance;
  report.motions_used = calibration.pairs_used;
  report.motions_rejected = 0;
  report.method = method;
  report.stations_total = stations_total;
  report.stations_used = static_cast<int64_t>(calibration.used.size());
  report.stations_rejected = calibration.rejected;
  if (calibration.refined) {
    report.noise = calibration.noise;
    report.noise_estimated = noise_estimated;
  }
  return report;
}

std::string ToJson(const CalibrationReport& report) {
  OrderedJson doc;
  doc["setup"] = SetupName(report.setup);
  doc["status"] = core::ToString(report.status);
  doc["message"] = report.message;
  doc[XKey(report.setup)] = PoseJson(report.X);
  doc["scale"] = report.scale ? OrderedJson(*report.scale) : OrderedJson(nullptr);
  doc["scale_stddev"] = report.scale_stddev && std::isfinite(*report.scale_stddev)
                            ? OrderedJson(*report.scale_stddev)
                            : OrderedJson(nullptr);
  doc["scales"] = OrderedJson::array();
  for (double s : report.scales) {
    doc["scales"].push_back(std::isfinite(s) ? OrderedJson(s) : OrderedJson(nullptr));
  }

  const core::Observability& o = report.observability;
  OrderedJson observability;
  observability["rotation"] = o.rotation;
  observability["translation"] = core::ToString(o.translation);
  observability["free_axis"] = o.translation == core::TranslationObservability::kLine
                                   ? VectorJson(o.free_axis)
                                   : OrderedJson(nullptr);
  observability["scale"] = o.scale;
  doc["observability"] = std::move(observability);

  const core::Conditioning& c = report.conditioning;
  OrderedJson conditioning;
  conditioning["rotation_eigenvalues"] = VectorJson(c.rotation_eigenvalues);
  conditioning["translation_eigenvalues"] = VectorJson(c.translation_eigenvalues);
  conditioning["rotation_gap"] = c.rotation_gap;
  conditioning["rotation_excitation_rad"] = c.rotation_excitation_rad;
  conditioning["axis_spread_rad"] = c.axis_spread_rad;
  OrderedJson unobservable = OrderedJson::array();
  for (const core::Vector6d& direction : c.unobservable) {
    unobservable.push_back(VectorJson(direction));
  }
  conditioning["unobservable"] = std::move(unobservable);
  conditioning["motion_case"] = core::ToString(o.motion_case);
  doc["conditioning"] = std::move(conditioning);

  doc["residuals"] = {{"rotation_deg_rms", report.residuals.rotation_deg_rms},
                      {"translation_m_rms", report.residuals.translation_m_rms}};
  doc["covariance"] = RowsJson(report.covariance);
  doc["motions"] = {{"used", report.motions_used}, {"rejected", report.motions_rejected}};
  doc["method"] = report.method;
  OrderedJson rejected = OrderedJson::array();
  for (const core::RejectedStation& r : report.stations_rejected) {
    rejected.push_back({{"index", r.index}, {"utime", r.utime}, {"reason", r.reason}});
  }
  doc["stations"] = {{"total", report.stations_total},
                     {"used", report.stations_used},
                     {"rejected", std::move(rejected)}};
  if (report.noise) {
    doc["noise"] = {{"robot_rot_rad", report.noise->robot_rot_rad},
                    {"robot_trans", report.noise->robot_trans_m},
                    {"camera_rot_rad", report.noise->camera_rot_rad},
                    {"camera_trans", report.noise->camera_trans_m},
                    {"estimated", report.noise_estimated}};
    if (report.noise->camera_pixel_sigma > 0.0) {
      doc["noise"]["camera_pixel_sigma"] = report.noise->camera_pixel_sigma;
    }
  } else {
    doc["noise"] = nullptr;
  }
  doc["time_offset"] = {{"seconds", report.time_offset_s},
                        {"std_seconds", std::isfinite(report.time_offset_std_s)
                                            ? OrderedJson(report.time_offset_std_s)
                                            : OrderedJson(nullptr)},
                        {"estimated", report.time_offset_estimated}};
  return doc.dump(2) + "\n";
}

CalibrationReport ParseCalibrationJson(const std::string& text, const std::string& origin) {
  Reader reader(origin);
  Json doc;
  try {
    doc = Json::parse(text);
  } catch (const Json::parse_error& e) {
    // nlohmann's what() starts with "[json.exception.parse_error.101] "; keep the rest.
    std::string reason = e.what();
    const size_t bracket = reason.find("] ");
    if (bracket != std::string::npos) reason = reason.substr(bracket + 2);
    reader.Problem("", "invalid JSON: " + reason, LineOfOffset(text, e.byte));
    reader.ThrowIfAny();
  }
  if (!doc.is_object()) {
    reader.Problem("", "expected a JSON object at the top level");
    reader.ThrowIfAny();
  }

  CalibrationReport report;
  bool setup_ok = false;
  if (const Json* v = reader.Member(doc, "", "setup")) {
    setup_ok = reader.Enum(*v, "setup", kSetups, SetupName, &report.setup);
  }
  if (const Json* v = reader.Member(doc, "", "status")) {
    reader.Enum(*v, "status", kStatuses, StatusName, &report.status);
  }
  if (doc.contains("message")) reader.String(doc.at("message"), "message", &report.message);
  if (setup_ok) {
    const char* x_key = XKey(report.setup);
    if (const Json* v = reader.Object(doc, "", x_key)) ReadPose(&reader, *v, x_key, &report.X);
  }
  if (const Json* v = reader.Member(doc, "", "scale")) {
    double scale = 0.0;
    if (!v->is_null() && reader.Number(*v, "scale", NullIs::kError, &scale)) {
      if (std::isfinite(scale) && scale > 0.0) {
        report.scale = scale;
      } else {
        reader.Problem("scale", "expected a positive number or null, got " + v->dump());
      }
    }
  }
  if (doc.contains("scale_stddev") && !doc.at("scale_stddev").is_null()) {
    double stddev = 0.0;
    if (reader.Number(doc.at("scale_stddev"), "scale_stddev", NullIs::kError, &stddev)) {
      if (std::isfinite(stddev) && stddev >= 0.0) {
        report.scale_stddev = stddev;
      } else {
        reader.Problem("scale_stddev", "expected a number >= 0 or null, got " + doc.at("scale_stddev").dump());
      }
    }
  }
  if (doc.contains("scales")) {
    const Json* v = &doc.at("scales");
    if (!v->is_array()) {
      reader.Problem("scales", "expected an array of positive numbers, got " + v->dump());
    } else {
      for (size_t i = 0; i < v->size(); ++i) {
        const std::string key = "scales[" + std::to_string(i) + "]";
        double scale = 0.0;
        if (reader.Number((*v)[i], key, NullIs::kError, &scale)) {
          if (std::isfinite(scale) && scale > 0.0) {
            report.scales.push_back(scale);
          } else {
            reader.Problem(key, "expected a positive number, got " + (*v)[i].dump());
          }
        }
      }
    }
  }
  if (const Json* v = reader.Object(doc, "", "observability")) {
    ReadObservability(&reader, *v, &report.observability);
  }
  if (const Json* v = reader.Object(doc, "", "conditioning")) {
    ReadConditioning(&reader, *v, &report.conditioning, &report.observability.motion_case);
  }
  if (const Json* v = reader.Object(doc, "", "residuals")) {
    if (const Json* r = reader.Member(*v, "residuals", "rotation_deg_rms")) {
      reader.Number(*r, "residuals.rotation_deg_rms", NullIs::kNaN,
                    &report.residuals.rotation_deg_rms);
    }
    if (const Json* r = reader.Member(*v, "residuals", "translation_m_rms")) {
      reader.Number(*r, "residuals.translation_m_rms", NullIs::kNaN,
                    &report.residuals.translation_m_rms);
    }
  }
  if (const Json* v = reader.Member(doc, "", "covariance")) {
    reader.Matrix(*v, "covariance", NullIs::kNaN, &report.covariance);
  }
  if (const Json* v = reader.Object(doc, "", "motions")) {
    if (const Json* n = reader.Member(*v, "motions", "used")) {
      reader.Count(*n, "motions.used", &report.motions_used);
    }
    if (const Json* n = reader.Member(*v, "motions", "rejected")) {
      reader.Count(*n, "motions.rejected", &report.motions_rejected);
    }
  }
  if (const Json* v = reader.Member(doc, "", "method")) {
    reader.String(*v, "method", &report.method);
  }
  ReadOptionalSections(&reader, doc, &report);
  reader.ThrowIfAny();
  return report;
}

}  // namespace handeye::io
