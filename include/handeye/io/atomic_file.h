#pragma once

#include <string>

#include "handeye/core/error.h"

namespace handeye::io {

/// A failed file-system operation: what() names the operation, the path and the errno text;
/// kind() is ErrorKind::kIo.
class IoError : public Error {
 public:
  IoError(const std::string& operation, const std::string& path, int error_number);
  const std::string& path() const { return path_; }
  int error_number() const { return error_number_; }  ///< errno of the failed call

 private:
  std::string path_;
  int error_number_;
};

/// Replaces the file at `path` with `content` so that a reader, or the file after a crash or
/// power loss, sees either the old content or the new one, never a mix: writes a temporary
/// file in the same directory, fsyncs it, renames it over `path` and fsyncs the directory.
/// A file that existed keeps its permission bits; a new one gets 0666 minus the umask.
/// Throws IoError on failure; the temporary file is then removed and the target untouched,
/// except when only the final directory fsync fails (the new content is then in place but
/// its durability is not guaranteed).
void WriteFileAtomically(const std::string& path, const std::string& content);

/// The whole content of the file at `path`, bytes as they are. Throws IoError naming the path
/// and the errno when it cannot be opened or read.
std::string ReadTextFile(const std::string& path);

/// Creates the directory `path` and its missing parents; an existing directory is fine.
/// Throws IoError naming the path and the errno when it cannot be created (a file in the way,
/// no permission).
void CreateDirectories(const std::string& path);

}  // namespace handeye::io
