#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/core/hand_eye_solver.h"
#include "handeye/core/motion.h"

namespace handeye::core {

/// A station left out of the estimate, and why.
struct RejectedStation {
  int index = 0;      ///< position in the caller's station list
  int64_t utime = 0;  ///< the station's stamp, microseconds
  std::string reason;
};

/// Station-level outlier screening (see FindConsensus and CalibrateStations).
struct ScreeningOptions {
  bool enabled = true;
  /// Fewer stations than this are not screened: a consensus needs a majority that can outvote
  /// an outlier, and the rejection test needs residual degrees of freedom.
  int min_stations = 6;
  /// Minimal-sample hypotheses (station triplets) drawn; every triplet when there are fewer.
  /// With a fifth of the stations wrong, a triplet is clean with probability 0.51 and 64
  /// draws all miss with probability 1e-20.
  int max_hypotheses = 64;
  uint64_t seed = 1;
  /// A station agrees with the consensus when its rotation and its translation residual are
  /// both within this many robust standard deviations of the best hypothesis' residuals. The
  /// hypothesis comes from three noisy stations, so this is generous; the final rejection
  /// test against the fitted noise model decides.
  double consensus_sigmas = 5.0;
  /// Probability that the final test rejects a good station anywhere in the set: the
  /// whitened residual of each station is tested against the chi-square (6 dof) quantile at
  /// 1 - outlier_probability / n (a Bonferroni bound over the n stations).
  double outlier_probability = 0.01;
  /// Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

/// The best minimal-sample hypothesis and which stations agree with it.
struct ConsensusResult {
  bool ok = false;
  std::string message;
  /// The hypothesis (X and, with unknown scale, its segment's scale); Z = T_base_ref or
  /// T_ee_ref from its three stations.
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d Z = Eigen::Isometry3d::Identity();
  std::vector<bool> inlier;  ///< per station
  /// Per station: rotation residual angle (rad) and translation residual (length unit; NaN
  /// where the hypothesis has no scale for the station's segment) of Z^-1 H X C.
  std::vector<double> rotation_residual_rad;
  std::vector<double> translation_residual;
  /// Robust standard deviations (per component) of the residuals above.
  double rotation_sigma_rad = 0.0;
  double translation_sigma = 0.0;
  int hypotheses = 0;  ///< usable hypotheses scored
};

/// Consensus over stations by least median of squares on minimal samples: hypotheses X from
/// station triplets (the two-step linear solution of their three pairs; partial solutions
/// of Table 1 are usable, since what they leave free is absorbed by Z), each scored by the
/// medians of its rotation and translation residuals over at most 64 stations spread evenly
/// over the set, each median divided by the smallest over the hypotheses so that the score
/// has no unit; the best is evaluated on every station. Deterministic in
/// options.seed. Needs at least three stations; fails (ok false) when no triplet gives a
/// usable hypothesis.
ConsensusResult FindConsensus(const std::vector<Station>& stations, Setup setup,
                              const SolverOptions& solver, const ScreeningOptions& options);

/// The p-quantile of the chi-square distribution with k >= 1 degrees of freedom, p in (0, 1):
/// exact (to 1e-12 relative, by bisection on the closed-form tail) for even k, the
/// Wilson-Hilferty approximation (about 1 % in the far tail) for odd k.
double ChiSquareQuantile(double p, int k);

/// The p-quantile of 6 F(6, dof), p in (0, 1), dof > 0: the distribution of a station's
/// whitened squared residual r^T S^-1 r when S was scaled by noise estimated from residuals
/// with dof degrees of freedom (the studentized station test; it tends to ChiSquareQuantile(p,
/// 6) as dof grows). Exact when the noise estimate is independent of the station tested; the
/// fit's estimate includes it, which makes the threshold slightly conservative. Exact to 1e-12 relative: the tail of F(6, dof) has the closed form
/// (1 - x)^b (1 + b x + b (b + 1) x^2 / 2), b = dof / 2, x = 6 f / (6 f + dof).
double StudentizedStationQuantile(double p, double dof);

}  // namespace handeye::core
