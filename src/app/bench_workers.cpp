#include "bench_workers.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "handeye/io/atomic_file.h"

extern char** environ;

namespace handeye::app {

VispWorkers::~VispWorkers() {
  for (Worker& w : workers_) {
    if (w.pid > 0) {
      kill(w.pid, SIGTERM);
      int status = 0;
      waitpid(w.pid, &status, 0);
    }
  }
  std::error_code ignored;
  if (!dir_.empty()) std::filesystem::remove_all(dir_, ignored);
}

bool VispWorkers::Start(const std::vector<vision::PeerTrial>& trials, int workers,
                        std::string* error) {
  trial_count_ = trials.size();
  std::string pattern =
      (std::filesystem::temp_directory_path() / "handeye-bench-XXXXXX").string();
  if (mkdtemp(pattern.data()) == nullptr) {
    *error = std::string("cannot create a temporary directory: ") + std::strerror(errno);
    return false;
  }
  dir_ = pattern;
  const int n = std::max(1, std::min<int>(workers, static_cast<int>(trials.size())));
  for (int k = 0; k < n; ++k) {
    // Interleaved slices: neighbouring trials cost about the same.
    std::vector<vision::PeerTrial> slice;
    Worker w;
    for (size_t t = static_cast<size_t>(k); t < trials.size(); t += static_cast<size_t>(n)) {
      slice.push_back(trials[t]);
      w.ids.push_back(trials[t].id);
    }
    const std::string input = dir_ + "/in" + std::to_string(k) + ".txt";
    w.output = dir_ + "/out" + std::to_string(k) + ".txt";
    try {
      io::WriteFileAtomically(input, vision::FormatPeerTrials(slice));
    } catch (const std::exception& e) {
      *error = e.what();
      return false;
    }
    // Standard output to /dev/null: ViSP prints there, and it belongs to the parent's report.
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    std::string exe = "/proc/self/exe";
    std::string flag = "--visp-worker";
    std::string out = w.output;
    std::string in = input;
    char* argv[] = {exe.data(), flag.data(), in.data(), out.data(), nullptr};
    const int rc = posix_spawn(&w.pid, exe.c_str(), &actions, nullptr, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
      w.pid = -1;
      *error = std::string("posix_spawn: ") + std::strerror(rc);
      return false;
    }
    workers_.push_back(std::move(w));
  }
  return true;
}

bool VispWorkers::Finish(std::vector<vision::PeerResult>* results, std::string* error) {
  std::map<std::string, vision::PeerResult> by_id;
  bool ok = true;
  for (Worker& w : workers_) {
    int status = 0;
    const pid_t done = waitpid(w.pid, &status, 0);
    w.pid = -1;
    if (done < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      *error = "a ViSP worker failed (status " + std::to_string(status) + ")";
      ok = false;
      continue;
    }
    try {
      for (vision::PeerTrialResult& r : vision::ParsePeerResults(io::ReadTextFile(w.output)).results) {
        by_id[r.trial_id] = std::move(r.result);
      }
    } catch (const std::exception& e) {
      *error = std::string("ViSP worker output: ") + e.what();
      ok = false;
    }
  }
  if (!ok) return false;
  results->assign(trial_count_, vision::PeerResult());
  size_t k = 0;
  // Trial order: worker k holds trials k, k + n, ...
  const size_t n = workers_.size();
  for (size_t w = 0; w < n; ++w) {
    for (size_t j = 0; j < workers_[w].ids.size(); ++j) {
      const auto found = by_id.find(workers_[w].ids[j]);
      if (found == by_id.end()) {
        *error = "ViSP worker output lacks trial " + workers_[w].ids[j];
        return false;
      }
      (*results)[w + j * n] = found->second;
      ++k;
    }
  }
  return k == trial_count_;
}

int RunVispWorker(const std::string& input, const std::string& output) {
  try {
    vision::PeerHarnessOutput out;
    out.version = "visp";
    for (const vision::PeerTrial& trial : vision::ParsePeerTrials(io::ReadTextFile(input))) {
      vision::PeerTrialResult r;
      r.trial_id = trial.id;
      r.method = vision::PeerMethod::kVisp;
      r.result = vision::SolveWithPeer(vision::PeerMethod::kVisp, trial.setup, trial.stations);
      out.results.push_back(std::move(r));
    }
    io::WriteFileAtomically(output, vision::FormatPeerResults(out));
  } catch (const std::exception& e) {
    std::cerr << "handeye-bench --visp-worker: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace handeye::app
