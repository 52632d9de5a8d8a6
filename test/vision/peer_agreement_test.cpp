// Our solvers against OpenCV's and ViSP's on identical data: equal on exact data, and within
// the noise of each other on the OpenCV protocol.

#include <algorithm>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/core/incremental_estimator.h"
#include "handeye/core/refinement.h"
#include "handeye/core/synthetic.h"
#include "handeye/vision/peer_solvers.h"
#include "support/matchers.h"

namespace handeye::vision {
namespace {

using test::IsometryNear;
using test::RotationError;
using test::TranslationError;

core::HandEyeSolution Linear(const core::SyntheticDataset& data, core::LinearMethod method) {
  core::EstimatorOptions eo;
  eo.solver.method = method;
  core::IncrementalEstimator est(eo);
  for (const auto& p : core::MakePairs(data.setup, data.stations, core::PairPolicy::kAll)) est.AddPair(p);
  return est.Solve();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST_CASE("Exact data: ours and every peer give the same X", "[peers][agreement]") {
  const int seed = GENERATE(range(0, 10));
  const core::Setup setup = GENERATE(core::Setup::kEyeInHand, core::Setup::kEyeToHand);
  core::ProtocolOptions po;
  po.noise_scale = 0.0;
  po.setup = setup;
  const core::SyntheticDataset data = core::MakeProtocolDataset(po, static_cast<uint64_t>(seed));
  const core::HandEyeSolution ours = Linear(data, core::LinearMethod::kTwoStep);
  REQUIRE(ours.usable());
  for (PeerMethod m : {PeerMethod::kTsai, PeerMethod::kPark, PeerMethod::kHoraud,
                       PeerMethod::kAndreff, PeerMethod::kDaniilidis, PeerMethod::kVisp}) {
    const PeerResult peer = SolveWithPeer(m, setup, data.stations);
    INFO(ToString(m) << ": " << peer.message);
    REQUIRE(peer.ok);
    // Both are exact to ~1e-12 on this data (peer_solvers_test.cpp states each method's).
    CHECK_THAT(peer.X, IsometryNear(ours.X, 1e-9, 1e-9));
  }
}

TEST_CASE("Noisy protocol data: ours agree with the peers within the noise", "[peers][agreement]") {
  // At the protocol's noise every method is off the truth by ~0.15 deg and ~11 mm (median);
  // two estimates of the same data must then differ by no more than that order, and never by
  // a gross amount.
  const core::PoseNoise noise;  // the protocol's levels are the defaults
  std::vector<double> rot_diff;
  std::vector<double> trans_diff;
  for (int seed = 0; seed < 60; ++seed) {
    const core::SyntheticDataset data =
        core::MakeProtocolDataset(core::ProtocolOptions(), static_cast<uint64_t>(seed));
    const core::HandEyeSolution joint = Linear(data, core::LinearMethod::kJoint);
    REQUIRE(joint.status == core::HandEyeSolution::Status::kFull);
    core::RefinementOptions ro;
    ro.noise = noise;
    const core::RefinementResult refined =
        core::RefineHandEye(data.stations, data.setup, joint.X, {}, ro);
    REQUIRE(refined.usable());
    for (PeerMethod m : {PeerMethod::kPark, PeerMethod::kDaniilidis, PeerMethod::kVisp}) {
      const PeerResult peer = SolveWithPeer(m, data.setup, data.stations);
      REQUIRE(peer.ok);
      for (const Eigen::Isometry3d& X : {joint.X, refined.X}) {
        rot_diff.push_back(RotationError(X, peer.X));
        trans_diff.push_back(TranslationError(X, peer.X));
        CHECK(rot_diff.back() < 1.0 * M_PI / 180.0);
        CHECK(trans_diff.back() < 0.06);
      }
    }
  }
  INFO("median difference " << Median(rot_diff) * 180.0 / M_PI << " deg, "
                            << Median(trans_diff) * 1000.0 << " mm");
  CHECK(Median(rot_diff) < 0.25 * M_PI / 180.0);
  CHECK(Median(trans_diff) < 0.015);
}

}  // namespace
}  // namespace handeye::vision
