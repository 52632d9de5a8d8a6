#pragma once

// The vision module of `handeye`: the commands that need OpenCV and ViSP (chessboard detection
// for `calibrate --log`, the reference solvers of `calibrate --method tsai|...|visp`, and the
// renderer of `synth`) live in a MODULE library, handeye-vision.so, that the executable opens
// on first use. `handeye` itself links only core, robot and io, so that `--version`, `generate`
// and calibration from pose files never load OpenCV or ViSP.
//
// The module is looked up relative to the running executable (/proc/self/exe), never through a
// path compiled in: beside it (the build tree), then in HANDEYE_MODULE_DIR_FROM_BIN relative to
// its directory (the install tree: bin/../lib/handeye/).

#include <cstdint>
#include <string>
#include <vector>

#include "handeye/core/error.h"
#include "handeye/core/motion.h"
#include "handeye/io/scenario_file.h"
#include "handeye/vision/peer_solvers.h"
#include "image_stations.h"
#include "log_stations.h"
#include "synth_world.h"

namespace handeye::app {

/// File name of the module, and the symbol it exports.
inline constexpr const char* kVisionModuleFile = "handeye-vision.so";
inline constexpr const char* kVisionModuleEntry = "handeye_vision_module";

/// Bumped whenever VisionModuleApi changes.
inline constexpr uint32_t kVisionModuleAbi = 3;

/// What the module provides: plain C++ functions over the project's structs. The module and the
/// executable are built together (the version string must match), so C++ types cross safely;
/// exceptions thrown inside (io::IoError, io::InputError, std::invalid_argument, ...) reach the
/// caller as they would from a direct call.
struct VisionModuleApi {
  uint32_t abi = 0;                 ///< kVisionModuleAbi
  uint32_t size = 0;                ///< sizeof(VisionModuleApi)
  const char* version = nullptr;    ///< the project version the module was built with
  /// StationsFromLog (log_stations.h).
  LogStations (*stations_from_log)(const std::string& log_path, const io::Scenario& config,
                                   const LogStationOptions& options) = nullptr;
  /// vision::SolveWithPeer (peer_solvers.h).
  vision::PeerResult (*solve_with_peer)(vision::PeerMethod method, core::Setup setup,
                                        const std::vector<core::Station>& stations) = nullptr;
  /// SynthesizeWorld (synth_world.h).
  SynthSummary (*synthesize_world)(const io::Scenario& scenario,
                                   const std::string& out_dir) = nullptr;
  /// DetectInImages (image_stations.h).
  std::vector<ImageDetection> (*detect_in_images)(const std::vector<std::string>& paths,
                                                  const std::string& intrinsics_path,
                                                  const std::string& target_spec) = nullptr;
};

/// The module cannot be found, opened or does not match this executable; kind() is
/// ErrorKind::kMissingModule.
struct VisionModuleError : Error {
  explicit VisionModuleError(const std::string& message)
      : Error(ErrorKind::kMissingModule, message) {}
};

/// The module, opened on the first call (thread-safe) and kept for the life of the process.
/// `needed_for` names what asked for it (e.g. "calibrate --log"), for the message of the
/// VisionModuleError thrown when it cannot be loaded: the paths tried and why each failed.
const VisionModuleApi& LoadVisionModule(const std::string& needed_for);

}  // namespace handeye::app
