#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "handeye/core/motion.h"

namespace handeye::io {

/// What the daemon persists between runs: its stations (the accumulators and the estimate are
/// recomputed from them, deterministically) and the counters a restart should not lose.
struct DaemonState {
  core::Setup setup = core::Setup::kEyeInHand;
  /// The stations' camera translations are in metres (a target's poses, the target mode);
  /// false: each segment's are up to its own scale (the targetless reconstruction's). The
  /// two cannot be mixed: a daemon refuses a state of the other kind.
  bool metric = true;
  std::vector<core::Station> stations;
  int64_t estimates_published = 0;  ///< the estimate_t sequence continues from here
};

/// The state file's text: a JSON object {"format": "handeyed-state", "version": 2, "setup",
/// "scale" ("metric" or "unknown"), "estimates_published", "stations": [{"utime", "segment",
/// "T_base_ee", "T_cam_ref" and,
/// when known, "camera_covariance"}, ...], "checksum"}, poses as 16 numbers row-major, the
/// camera covariance shape as 36, the checksum the FNV-1a 64 hash (16 hex digits) of the text
/// of the other members; doubles with enough digits to read back exactly.
std::string DaemonStateToJson(const DaemonState& state);

/// Parses the text DaemonStateToJson writes; checks format, version (version 1 files, which did
/// not say their scale, are refused: both modes wrote them), checksum, that every
/// pose is a finite rigid transform and every camera covariance 36 finite numbers of a
/// symmetric matrix. Throws InputError naming `origin` and what is wrong.
DaemonState ParseDaemonState(const std::string& text, const std::string& origin);

}  // namespace handeye::io
