// The entry point of handeye-vision.so (vision_module.h): the functions of the commands that
// need OpenCV and ViSP, for `handeye` to call through dlopen.

#include "handeye/vision/peer_solvers.h"
#include "image_stations.h"
#include "log_stations.h"
#include "synth_world.h"
#include "vision_module.h"

#ifndef HANDEYE_VERSION
#define HANDEYE_VERSION "unknown"
#endif

namespace {

handeye::app::VisionModuleApi MakeApi() {
  handeye::app::VisionModuleApi api;
  api.abi = handeye::app::kVisionModuleAbi;
  api.size = sizeof(handeye::app::VisionModuleApi);
  api.version = HANDEYE_VERSION;
  api.stations_from_log = &handeye::app::StationsFromLog;
  api.solve_with_peer = &handeye::vision::SolveWithPeer;
  api.synthesize_world = &handeye::app::SynthesizeWorld;
  api.detect_in_images = &handeye::app::DetectInImages;
  return api;
}

}  // namespace

extern "C" __attribute__((visibility("default"))) const handeye::app::VisionModuleApi*
handeye_vision_module() {
  static const handeye::app::VisionModuleApi api = MakeApi();
  return &api;
}
