#include "vision_module.h"

#include <dlfcn.h>
#include <unistd.h>

#include <mutex>
#include <string>
#include <vector>

// Relative to the executable's directory; set by CMake (bin -> lib/handeye).
#ifndef HANDEYE_MODULE_DIR_FROM_BIN
#define HANDEYE_MODULE_DIR_FROM_BIN "../lib/handeye"
#endif
#ifndef HANDEYE_VERSION
#define HANDEYE_VERSION "unknown"
#endif

namespace handeye::app {
namespace {

// The directory of the running executable, empty when /proc/self/exe cannot be read.
std::string ExecutableDir() {
  std::vector<char> buffer(4096);
  const ssize_t n = readlink("/proc/self/exe", buffer.data(), buffer.size() - 1);
  if (n <= 0) return std::string();
  const std::string path(buffer.data(), static_cast<size_t>(n));
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? std::string(".") : path.substr(0, slash);
}

using EntryFunction = const VisionModuleApi* (*)();

// Opens one candidate; on failure returns nullptr and says why in *why.
const VisionModuleApi* TryOpen(const std::string& path, std::string* why) {
  if (access(path.c_str(), F_OK) != 0) {
    *why = "no such file";
    return nullptr;
  }
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    const char* error = dlerror();
    *why = error != nullptr ? error : "dlopen failed";
    return nullptr;
  }
  auto entry = reinterpret_cast<EntryFunction>(dlsym(handle, kVisionModuleEntry));
  if (entry == nullptr) {
    *why = std::string("no symbol ") + kVisionModuleEntry;
    dlclose(handle);
    return nullptr;
  }
  const VisionModuleApi* api = entry();
  if (api == nullptr || api->abi != kVisionModuleAbi || api->size != sizeof(VisionModuleApi) ||
      api->version == nullptr || std::string(api->version) != HANDEYE_VERSION) {
    *why = std::string("built for another handeye (module version ") +
           (api != nullptr && api->version != nullptr ? api->version : "?") + ", this is " +
           HANDEYE_VERSION + ")";
    dlclose(handle);
    return nullptr;
  }
  // Kept open for the life of the process: the functions are called until exit.
  return api;
}

struct Loaded {
  const VisionModuleApi* api = nullptr;
  std::string failure;  // the paths tried and why, when api is null
};

Loaded Load() {
  Loaded loaded;
  const std::string dir = ExecutableDir();
  if (dir.empty()) {
    loaded.failure = "/proc/self/exe cannot be read, so the module cannot be located";
    return loaded;
  }
  const std::vector<std::string> candidates = {
      dir + "/" + kVisionModuleFile,
      dir + "/" + HANDEYE_MODULE_DIR_FROM_BIN + "/" + kVisionModuleFile};
  for (const std::string& path : candidates) {
    std::string why;
    loaded.api = TryOpen(path, &why);
    if (loaded.api != nullptr) return loaded;
    loaded.failure += (loaded.failure.empty() ? "" : "; ") + path + ": " + why;
  }
  return loaded;
}

}  // namespace

const VisionModuleApi& LoadVisionModule(const std::string& needed_for) {
  static std::once_flag once;
  static Loaded loaded;
  std::call_once(once, [] { loaded = Load(); });
  if (loaded.api == nullptr) {
    throw VisionModuleError(needed_for + " needs the vision module " + kVisionModuleFile +
                            " (OpenCV, ViSP), which is not installed or does not load (" +
                            loaded.failure + ")");
  }
  return *loaded.api;
}

}  // namespace handeye::app
