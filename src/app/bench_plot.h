#pragma once

#include <string>

#include "bench_report.h"

namespace handeye::app {

/// Draws the benchmark's figure: median rotation and translation error against each sweep
/// parameter (ours, the best OpenCV method of each version per scenario, ViSP; log-log), and
/// the update and batch times against the station count. Writes a PNG atomically; throws
/// io::IoError when the file cannot be written and std::runtime_error when encoding fails.
void WriteBenchPlot(const BenchRun& run, const std::string& path);

}  // namespace handeye::app
