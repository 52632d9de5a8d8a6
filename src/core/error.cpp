#include "handeye/core/error.h"

#include <cstdio>
#include <cstdlib>

namespace handeye {

const char* ToString(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kBadInput: return "bad input";
    case ErrorKind::kBadOption: return "bad option";
    case ErrorKind::kIo: return "I/O";
    case ErrorKind::kBus: return "bus";
    case ErrorKind::kKinematics: return "kinematics";
    case ErrorKind::kImageDecode: return "image decode";
    case ErrorKind::kMissingModule: return "missing module";
  }
  return "unknown";
}

namespace internal {

void CheckFailed(const char* condition, const char* file, int line, const std::string& message) {
  std::fprintf(stderr, "%s:%d: check failed: %s: %s\n", file, line, condition, message.c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace internal
}  // namespace handeye
