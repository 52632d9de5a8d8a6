#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/calibration.h"
#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/lie.h"
#include "handeye/core/motion.h"
#include "handeye/core/refinement.h"
#include "handeye/core/station_screening.h"
#include "handeye/io/pose_file.h"

namespace handeye::io {

/// A hand-eye calibration result as persisted in calibration.json, by `handeye calibrate
/// --output` and by the daemon (which reloads it on start).
struct CalibrationReport {
  core::Setup setup = core::Setup::kEyeInHand;
  /// Whether X is fully determined (see core::HandEyeSolution::Status).
  core::HandEyeSolution::Status status = core::HandEyeSolution::Status::kInsufficient;
  std::string message;  ///< human-readable summary of the solve; may be empty
  /// T_ee_cam (eye-in-hand) or T_base_cam (eye-to-hand), metres.
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  /// Metres per camera unit in unknown-scale (SfM) mode; nullopt when the scale is known.
  /// With several segments (tracking restarted), the first segment's.
  std::optional<double> scale;
  /// 1-sigma of `scale` where the solver gave one (the refinement), metres per camera unit.
  std::optional<double> scale_stddev;
  /// Every segment's scale in segment order (unknown-scale mode); empty when known.
  std::vector<double> scales;
  core::Observability observability;
  core::Conditioning conditioning;
  core::Residuals residuals;
  /// Covariance of X's right perturbation X Exp(d), d = [omega; v] (rad, m): rotation first.
  core::Matrix6d covariance = core::Matrix6d::Zero();
  int64_t motions_used = 0;      ///< motion pairs that passed the gate
  int64_t motions_rejected = 0;  ///< motion pairs the gate rejected
  std::string method;            ///< how X was computed, e.g. "two-step" or "joint"
  /// Stations given, stations the estimate rests on, and those left out with the reason.
  int64_t stations_total = 0;
  int64_t stations_used = 0;
  std::vector<core::RejectedStation> stations_rejected;
  /// The noise model the estimate was weighted with (1 sigma per pose; translations in the
  /// poses' length unit); nullopt when no refinement ran.
  std::optional<core::PoseNoise> noise;
  bool noise_estimated = false;  ///< noise came from the residuals, not from the options
  /// Camera-to-robot clock offset added to camera stamps, seconds; std_seconds NaN unless
  /// estimated.
  double time_offset_s = 0.0;
  double time_offset_std_s = std::numeric_limits<double>::quiet_NaN();
  bool time_offset_estimated = false;
};

/// calibration.json's content (and `handeye calibrate --output`'s) for a calibration over
/// `stations_total` stations: `solution` and `method` (the calibration's own, or a reference
/// method's on the stations it kept), the stations used and rejected and the pair count of
/// `calibration`, and its noise when refined (estimated when `noise_estimated`). Time offset
/// fields keep their defaults.
CalibrationReport MakeCalibrationReport(const core::Calibration& calibration,
                                        const core::HandEyeSolution& solution,
                                        const std::string& method, core::Setup setup,
                                        bool known_scale, int64_t stations_total,
                                        bool noise_estimated);

/// The calibration.json text of `report`: a JSON object, 2-space indent, doubles with enough
/// digits to read back exactly, trailing newline. Keys in order: "setup" ("eye-in-hand" |
/// "eye-to-hand"), "status" ("full" | "partial" | "insufficient"), "message", then "T_ee_cam"
/// (eye-in-hand) or "T_base_cam" (eye-to-hand) as {"translation": [x, y, z], "quaternion_xyzw":
/// [x, y, z, w] with w >= 0, "matrix": 4 rows of 4}; "scale" (number or null: the first
/// segment's); "scale_stddev" (its 1-sigma, or null where not computed: the linear
/// solutions); "scales" (one number per segment, [] when the scale is known);
/// "observability": {"rotation": bool, "translation": "full" | "line" | "none", "free_axis":
/// [x, y, z] or null (null unless translation is "line"), "scale": bool}; "conditioning":
/// {"rotation_eigenvalues": [9], "translation_eigenvalues": [3], "rotation_gap",
/// "rotation_excitation_rad", "axis_spread_rad", "unobservable": [[6], ...], "motion_case":
/// "insufficient" | "pure-translation" | "single-axis" | "pure-rotation" | "general"};
/// "residuals": {"rotation_deg_rms", "translation_m_rms"}; "covariance": 6 rows of 6, rotation
/// first, radians and metres; "motions": {"used", "rejected"}; "method": string; "stations":
/// {"total", "used", "rejected": [{"index", "utime", "reason"}, ...]}; "noise":
/// {"robot_rot_rad", "robot_trans", "camera_rot_rad", "camera_trans", "estimated"} or null;
/// "time_offset": {"seconds", "std_seconds" (null unless estimated), "estimated"}.
/// JSON has no NaN or infinity: a non-finite number is written as null. ParseCalibrationJson
/// reads null back as NaN in conditioning, residuals and covariance, and rejects it elsewhere.
std::string ToJson(const CalibrationReport& report);

/// Parses the text ToJson writes. `origin` (usually the file path) prefixes every problem.
/// Keys not listed above are ignored; "message", "scales", "stations", "noise" and
/// "time_offset" may be absent (files written before they existed). Throws InputError listing every
/// problem at once: JSON syntax errors with their line, missing keys and values of the wrong
/// type, size or name with the dotted key (e.g. "conditioning.rotation_eigenvalues"), a
/// quaternion norm more than 1e-3 from 1 and a matrix that disagrees with translation and
/// quaternion_xyzw by more than 1e-6. X is rebuilt from translation and quaternion_xyzw.
CalibrationReport ParseCalibrationJson(const std::string& text, const std::string& origin);

}  // namespace handeye::io
