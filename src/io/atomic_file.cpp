#include "handeye/io/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>

namespace handeye::io {
namespace {

// Closes the descriptor and removes the temporary file unless released after the rename.
class TempFile {
 public:
  TempFile(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  ~TempFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!path_.empty()) ::unlink(path_.c_str());
  }
  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  // Closes the descriptor, reporting close(2) errors (which can carry delayed write errors).
  void Close() {
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) throw IoError("close", path_, errno);
  }
  void Release() { path_.clear(); }

 private:
  std::string path_;
  int fd_;
};

TempFile CreateTempFile(const std::string& directory, const std::string& name) {
  // The pid and a process-wide counter make the name unique among concurrent writers; O_EXCL
  // guarantees it, and a leftover from a crashed process is skipped.
  static std::atomic<unsigned> counter{0};
  for (int attempt = 0;; ++attempt) {
    const std::string path = directory + "/." + name + ".tmp." + std::to_string(::getpid()) +
                             "." + std::to_string(counter++);
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) return TempFile(path, fd);
    if (errno != EEXIST || attempt >= 100) {
      throw IoError("create temporary file", directory, errno);
    }
  }
}

void WriteAll(const TempFile& file, const std::string& content) {
  const char* data = content.data();
  size_t left = content.size();
  while (left > 0) {
    const ssize_t n = ::write(file.fd(), data, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw IoError("write", file.path(), errno);
    }
    data += n;
    left -= static_cast<size_t>(n);
  }
}

void SyncDirectory(const std::string& directory) {
  const int fd = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw IoError("open directory", directory, errno);
  const int result = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  if (result != 0) throw IoError("fsync directory", directory, error);
}

}  // namespace

IoError::IoError(const std::string& operation, const std::string& path, int error_number)
    : Error(ErrorKind::kIo, path + ": " + operation + " failed: " + std::strerror(error_number)),
      path_(path),
      error_number_(error_number) {}

void WriteFileAtomically(const std::string& path, const std::string& content) {
  const std::filesystem::path target(path);
  const std::string name = target.filename().string();
  if (name.empty() || name == "." || name == "..") throw IoError("write", path, EISDIR);
  const std::string directory =
      target.has_parent_path() ? target.parent_path().string() : std::string(".");

  TempFile temp = CreateTempFile(directory, name);
  struct stat existing;
  if (::stat(path.c_str(), &existing) == 0 &&
      ::fchmod(temp.fd(), existing.st_mode & 07777) != 0) {
    throw IoError("chmod", temp.path(), errno);
  }
  WriteAll(temp, content);
  if (::fsync(temp.fd()) != 0) throw IoError("fsync", temp.path(), errno);
  temp.Close();
  if (::rename(temp.path().c_str(), path.c_str()) != 0) throw IoError("rename", path, errno);
  temp.Release();
  SyncDirectory(directory);
}

std::string ReadTextFile(const std::string& path) {
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("open", path, errno != 0 ? errno : ENOENT);
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw IoError("read", path, errno != 0 ? errno : EIO);
  return text.str();
}

void CreateDirectories(const std::string& path) {
  std::error_code error;
  std::filesystem::create_directories(path, error);
  if (error) throw IoError("create directory", path, error.value());
}

}  // namespace handeye::io
