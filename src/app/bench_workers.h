#pragma once

#include <string>
#include <sys/types.h>
#include <vector>

#include "handeye/vision/peer_solvers.h"

namespace handeye::app {

/// ViSP's solver in child processes of this executable (`handeye-bench --visp-worker IN
/// OUT`), for the benchmark's second core: vpHandEyeCalibration::calibrate stacks its matrices
/// row block by row block, which is quadratic in the number of pairs (about 5 s for the 4950
/// pairs of 100 stations), and SolveWithPeer serialises ViSP calls within one process (it
/// redirects the process's standard output to capture ViSP's prints). The trials travel in
/// the PyPI harness's text formats, which round-trip every double exactly, so the results are
/// those of an in-process call.
class VispWorkers {
 public:
  VispWorkers() = default;
  ~VispWorkers();
  VispWorkers(const VispWorkers&) = delete;
  VispWorkers& operator=(const VispWorkers&) = delete;

  /// Splits `trials` over `workers` processes and starts them. False (with *error) when a
  /// worker cannot be started; the caller then solves in process.
  bool Start(const std::vector<vision::PeerTrial>& trials, int workers, std::string* error);
  /// Waits for the workers and returns one result per trial, in the order given to Start.
  /// False (with *error) when a worker failed or its output is incomplete.
  bool Finish(std::vector<vision::PeerResult>* results, std::string* error);

 private:
  struct Worker {
    pid_t pid = -1;
    std::string output;
    std::vector<std::string> ids;
  };
  std::string dir_;
  std::vector<Worker> workers_;
  size_t trial_count_ = 0;
};

/// The worker side: ViSP on every trial of `input` (harness input format), results written to
/// `output` (harness output format). Returns the process exit code.
int RunVispWorker(const std::string& input, const std::string& output);

}  // namespace handeye::app
