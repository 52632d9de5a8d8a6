// How honest the covariance handeyed publishes is on rendered images: over seeded synthetic
// runs (the short chessboard scenario, each with its own noise) the NEES of the final
// calibration.json against the truth. The target is the truth inside the 99 % ellipsoid in
// at least 95 % of runs with a mean NEES near 6. Each station carries the shape of its
// chessboard pose's covariance from the detection (vision::PoseCovarianceShape), which the
// refinement scales by one estimated image noise; measured (2026-12-17): 20 of 20 inside,
// mean 4.9 (with isotropic camera noise instead: 17 of 20, mean 8.9).

#include <cmath>
#include <cstdio>
#include <string>

#include <catch2/catch.hpp>

#include "handeye/core/lie.h"
#include "handeye/io/calibration_json.h"
#include "support/nees.h"
#include "support/run_handeye.h"
#include "support/synth_log.h"
#include "support/temp_dir.h"

namespace handeye::test {
namespace {

constexpr int kSeeds = 20;
// Chi-square(6) at 0.99.
constexpr double kChi2_6_99 = 16.8119;

TEST_CASE("over seeded runs the published covariance holds the truth", "[daemon][nees]") {
  double nees_sum = 0.0;
  int inside = 0;
  int converged = 0;
  std::string runs;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    TempDir dir("handeyed_nees_" + std::to_string(seed));
    std::string text = ShortChessboardScenario();
    const size_t at = text.find("\nseed: ");
    REQUIRE(at != std::string::npos);
    text.replace(at + 1, text.find('\n', at + 1) - at - 1, "seed: " + std::to_string(100 + seed));
    const SynthLog synth = Synthesise(dir, dir.Write("scenario.yaml", text));  // no other test reads it
    const RunResult r = Run(HANDEYED_BINARY, "--config " + synth.scenario + " --replay " +
                                                 synth.log + " --state-dir " + dir.Path("state"));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    const io::CalibrationReport report =
        io::ParseCalibrationJson(Slurp(dir.Path("state/calibration.json")), "calibration.json");
    if (report.status != core::HandEyeSolution::Status::kFull) continue;
    ++converged;
    const double nees = Nees(report.X, synth.X, report.covariance);
    nees_sum += nees;
    if (nees <= kChi2_6_99) ++inside;
    char entry[64];
    std::snprintf(entry, sizeof(entry), " %.1f(%zu rejected)", nees, report.stations_rejected.size());
    runs += entry;
  }
  const double mean = nees_sum / std::max(converged, 1);
  INFO("converged " << converged << " / " << kSeeds << ", mean NEES " << mean << ", inside "
                    << inside << "; NEES per run:" << runs);
  CHECK(converged == kSeeds);
  // Guards, not the target: a covariance 1.5x too small in sigma would put about 6 of 20
  // outside and the mean near 13.5.
  CHECK(inside >= 19);
  CHECK(mean > 4.0);
  CHECK(mean < 8.0);
}

}  // namespace
}  // namespace handeye::test
