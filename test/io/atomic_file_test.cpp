#include "handeye/io/atomic_file.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "support/matchers.h"
#include "support/temp_dir.h"

namespace handeye::io {
namespace {

using test::TempDir;
using test::Slurp;

namespace fs = std::filesystem;
using Catch::Matchers::Contains;



std::vector<std::string> Entries(const fs::path& directory) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(directory)) {
    names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

TEST_CASE("WriteFileAtomically creates and then replaces a file, leaving no temp files",
          "[atomic_file]") {
  TempDir dir;
  const std::string path = (dir.path() / "calibration.json").string();
  WriteFileAtomically(path, "first\n");
  CHECK(Slurp(path) == "first\n");
  // Binary content with NULs, larger than one write page.
  std::string big(100'000, '\0');
  for (size_t i = 0; i < big.size(); ++i) big[i] = static_cast<char>(i % 251);
  WriteFileAtomically(path, big);
  CHECK(Slurp(path) == big);
  WriteFileAtomically(path, "");
  CHECK(Slurp(path).empty());
  CHECK(Entries(dir.path()) == std::vector<std::string>{"calibration.json"});
}

TEST_CASE("WriteFileAtomically keeps the permission bits of the file it replaces",
          "[atomic_file]") {
  TempDir dir;
  const std::string path = (dir.path() / "state.bin").string();
  WriteFileAtomically(path, "old");
  REQUIRE(::chmod(path.c_str(), 0640) == 0);
  WriteFileAtomically(path, "new");
  struct stat st;
  REQUIRE(::stat(path.c_str(), &st) == 0);
  CHECK((st.st_mode & 07777) == 0640);
  CHECK(Slurp(path) == "new");
}

TEST_CASE("WriteFileAtomically into a missing directory throws IoError naming it",
          "[atomic_file]") {
  TempDir dir;
  const std::string path = (dir.path() / "missing" / "out.json").string();
  try {
    WriteFileAtomically(path, "x");
    FAIL("no IoError");
  } catch (const IoError& e) {
    CHECK(e.error_number() == ENOENT);
    CHECK(e.path() == (dir.path() / "missing").string());
    CHECK_THAT(std::string(e.what()), Contains((dir.path() / "missing").string()) &&
                                          Contains("No such file or directory"));
  }
  CHECK(Entries(dir.path()).empty());
}

TEST_CASE("WriteFileAtomically over a directory fails and removes its temp file",
          "[atomic_file]") {
  TempDir dir;
  const fs::path target = dir.path() / "occupied";
  fs::create_directories(target / "child");
  try {
    WriteFileAtomically(target.string(), "x");
    FAIL("no IoError");
  } catch (const IoError& e) {
    CHECK(e.path() == target.string());
    CHECK_THAT(std::string(e.what()), Contains(target.string()) && Contains("rename failed"));
  }
  CHECK(Entries(dir.path()) == std::vector<std::string>{"occupied"});
  CHECK(fs::is_directory(target / "child"));
}

TEST_CASE("WriteFileAtomically rejects a path without a file name", "[atomic_file]") {
  TempDir dir;
  const std::string path = dir.path().string() + "/";
  CHECK_THROWS_AS(WriteFileAtomically(path, "x"), IoError);
  CHECK_THROWS_MATCHES(WriteFileAtomically(path, "x"), Error, test::HasErrorKind(ErrorKind::kIo));
  CHECK(Entries(dir.path()).empty());
}

TEST_CASE("CreateDirectories makes the missing parents and accepts an existing directory",
          "[atomic_file]") {
  TempDir dir;
  const fs::path nested = dir.path() / "a" / "b" / "c";
  CreateDirectories(nested.string());
  CHECK(fs::is_directory(nested));
  CHECK_NOTHROW(CreateDirectories(nested.string()));
  CHECK(Entries(dir.path()) == std::vector<std::string>{"a"});
}

TEST_CASE("CreateDirectories under a file throws IoError naming the path", "[atomic_file]") {
  TempDir dir;
  const std::string file = dir.Write("plain", "x");
  const std::string path = file + "/out";
  try {
    CreateDirectories(path);
    FAIL("no IoError");
  } catch (const IoError& e) {
    CHECK(e.kind() == ErrorKind::kIo);
    CHECK(e.path() == path);
    CHECK(e.error_number() == ENOTDIR);
    CHECK_THAT(std::string(e.what()), Contains(path) && Contains("create directory failed"));
  }
  CHECK(Entries(dir.path()) == std::vector<std::string>{"plain"});
}

}  // namespace
}  // namespace handeye::io
