// pipeline::StationEstimator's two speeds: the linear update at once (AddQuick), the refined
// one taken in later (Job, Refine, Accept), and Add doing both.

#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/synthetic.h"
#include "handeye/pipeline/station_estimator.h"
#include "support/matchers.h"

namespace handeye::pipeline {
namespace {

using Catch::Matchers::Contains;

core::SyntheticDataset Protocol(int stations, uint64_t seed) {
  core::ProtocolOptions o;
  o.stations = stations;
  return core::MakeProtocolDataset(o, seed);
}

TEST_CASE("the quick update is the linear solution, never above the last refined status",
          "[estimator]") {
  const core::SyntheticDataset d = Protocol(16, 7);
  StationEstimator e(d.setup, EstimatorPolicy{});
  // Before any refinement: the linear solution, at most partial.
  for (int i = 0; i < 8; ++i) e.AddQuick(d.stations[static_cast<size_t>(i)]);
  CHECK_FALSE(e.latest().calibration.refined);
  CHECK(e.latest().calibration.method == "joint");
  CHECK(e.latest().status == io::EstimateStatus::kPartial);
  CHECK(e.RefinementPending());
  CHECK(e.refined().stations == 0);

  const RefinementJob job = e.Job();
  CHECK(job.stations.size() == 8);
  e.Accept(job, StationEstimator::Refine(job, e.setup(), e.policy()));
  CHECK_FALSE(e.RefinementPending());
  CHECK(e.latest().calibration.refined);
  CHECK(e.refined().stations == 8);
  const io::EstimateStatus refined_status = e.refined().status;

  // The next stations: linear again, over the refinement's stations and the new ones, capped
  // at the refined status; the refined update itself is not touched.
  e.AddQuick(d.stations[8]);
  CHECK_FALSE(e.latest().calibration.refined);
  CHECK(e.latest().stations == 9);
  CHECK(static_cast<int>(e.latest().status) <= static_cast<int>(refined_status));
  CHECK(e.refined().stations == 8);
  CHECK(e.RefinementPending());
  CHECK_THAT(e.latest().calibration.solution.X, test::IsometryNear(d.X, 1.0 * M_PI / 180.0, 0.05));
}

TEST_CASE("converged waits for min_converged_stations, and says so meanwhile", "[estimator]") {
  const core::SyntheticDataset d = Protocol(16, 7);
  StationEstimator plain(d.setup, EstimatorPolicy{});
  EstimatorPolicy policy;
  policy.min_converged_stations = 12;
  StationEstimator e(d.setup, policy);
  for (int i = 0; i < 16; ++i) {
    const io::EstimateStatus free_status = plain.Add(d.stations[static_cast<size_t>(i)]).status;
    const EstimatorUpdate& u = e.Add(d.stations[static_cast<size_t>(i)]);
    INFO("station " << i << ": " << u.note);
    if (static_cast<int>(u.calibration.used.size()) < 12) {
      CHECK(u.status != io::EstimateStatus::kConverged);
      if (free_status == io::EstimateStatus::kConverged) {
        CHECK(u.status == io::EstimateStatus::kPartial);
        CHECK_THAT(u.note, Contains("converged needs 12"));
      }
    } else {
      CHECK(u.status == free_status);
    }
  }
  CHECK(e.latest().status == io::EstimateStatus::kConverged);
  policy.min_converged_stations = -1;
  CHECK_THROWS_WITH(policy.Validate(), Contains("min_converged_stations"));
}

TEST_CASE("a new station that disagrees with the last refinement is kept out of the quick "
          "update and judged by the next refinement",
          "[estimator]") {
  const core::SyntheticDataset d = Protocol(16, 3);
  StationEstimator e(d.setup, EstimatorPolicy{});
  for (int i = 0; i < 15; ++i) e.Add(d.stations[static_cast<size_t>(i)]);
  REQUIRE(e.refined().status == io::EstimateStatus::kConverged);
  const Eigen::Isometry3d X_before = e.refined().calibration.solution.X;
  const size_t rejected_before = e.refined().calibration.rejected.size();

  core::Station bad = d.stations[15];
  bad.T_base_ee.translation().x() += 0.3;  // a stale robot pose
  e.AddQuick(bad);
  CHECK(e.latest().stations == static_cast<int>(e.refined().calibration.used.size()));
  CHECK_THAT(e.latest().note, Contains("1 new station(s) disagree with the last refinement"));
  // The linear solution over the agreeing stations stays near the refined one.
  CHECK_THAT(e.latest().calibration.solution.X, test::IsometryNear(X_before, 0.5 * M_PI / 180.0, 0.03));

  const RefinementJob job = e.Job();
  const EstimatorUpdate& u = e.Accept(job, StationEstimator::Refine(job, e.setup(), e.policy()));
  REQUIRE(u.calibration.rejected.size() == rejected_before + 1);
  CHECK(u.calibration.rejected.back().index == 15);
}

TEST_CASE("a refinement begun before a reset is ignored when it ends", "[estimator]") {
  const core::SyntheticDataset d = Protocol(10, 5);
  StationEstimator e(d.setup, EstimatorPolicy{});
  for (const core::Station& s : d.stations) e.AddQuick(s);
  const RefinementJob job = e.Job();
  e.Reset();
  CHECK(job.generation != e.generation());
  const EstimatorUpdate& u = e.Accept(job, StationEstimator::Refine(job, e.setup(), e.policy()));
  CHECK(u.stations == 0);
  CHECK(e.refined().stations == 0);
  CHECK(e.stations().empty());
  CHECK_FALSE(e.RefinementPending());
}

TEST_CASE("Add refines at once: the same updates as AddQuick followed by the refinement",
          "[estimator]") {
  const core::SyntheticDataset d = Protocol(12, 11);
  StationEstimator at_once(d.setup, EstimatorPolicy{});
  StationEstimator in_two(d.setup, EstimatorPolicy{});
  for (const core::Station& s : d.stations) {
    const EstimatorUpdate& a = at_once.Add(s);
    in_two.AddQuick(s);
    const RefinementJob job = in_two.Job();
    const EstimatorUpdate& b = in_two.Accept(job, StationEstimator::Refine(job, in_two.setup(), in_two.policy()));
    CHECK(a.status == b.status);
    CHECK(a.calibration.solution.X.isApprox(b.calibration.solution.X, 0.0));
  }
  CHECK(at_once.refined().status == io::EstimateStatus::kConverged);
}

}  // namespace
}  // namespace handeye::pipeline
