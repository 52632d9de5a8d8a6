#pragma once

// The project's error vocabulary (docs/architecture.md, "Errors"): one exception base,
// handeye::Error, whose kind says what failed, and one always-on check macro, HANDEYE_CHECK,
// for caller bugs and broken invariants. Invalid option values (every Options::Validate())
// throw std::invalid_argument; numerical outcomes are result values, never exceptions.

#include <stdexcept>
#include <string>

namespace handeye {

/// What failed. A caller that handles failures (the `handeye` command line mapping them to
/// exit statuses) switches on the kind, never on the exception's class.
enum class ErrorKind {
  kBadInput,       ///< a file or text from the user is malformed or inconsistent (io::InputError)
  kBadOption,      ///< the command line asks for something invalid or impossible with its inputs
  kIo,             ///< a file-system operation failed (io::IoError)
  kBus,            ///< the message bus refused: transport, publish, channel regex (io::BusError)
  kKinematics,     ///< a robot model cannot be built from its description (robot::KinematicsError)
  kImageDecode,    ///< an encoded image cannot be decoded (vision::ImageDecodeError)
  kMissingModule,  ///< a module to load is missing or does not match (app::VisionModuleError)
};

/// The kind in words: "bad input", "bad option", "I/O", "bus", "kinematics", "image decode",
/// "missing module".
const char* ToString(ErrorKind kind);

/// A failure of a public operation that the caller may handle: what() names what is wrong (the
/// file and line, the operation and path, the URL, ...), kind() what sort of failure it is.
/// Every exception class of the project derives from it.
class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const noexcept { return kind_; }

 private:
  ErrorKind kind_;
};

namespace internal {

/// Prints "file:line: check failed: condition: message" to stderr and aborts. Called by
/// HANDEYE_CHECK only.
[[noreturn]] void CheckFailed(const char* condition, const char* file, int line,
                              const std::string& message);

}  // namespace internal
}  // namespace handeye

/// Always-on check of a precondition or invariant: a caller bug, never bad user input. When
/// `condition` is false, prints it with file:line and `message` (a string, evaluated only then)
/// to stderr and aborts, whatever NDEBUG says.
#define HANDEYE_CHECK(condition, message)                                              \
  do {                                                                                 \
    if (!(condition)) {                                                                \
      ::handeye::internal::CheckFailed(#condition, __FILE__, __LINE__, (message));     \
    }                                                                                  \
  } while (false)
