#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "handeye/core/motion.h"

namespace handeye::core {

using Matrix9d = Eigen::Matrix<double, 9, 9>;
using Vector9d = Eigen::Matrix<double, 9, 1>;
using Matrix13d = Eigen::Matrix<double, 13, 13>;

/// Most scale segments an accumulator holds: it bounds every solver matrix, so that solves
/// run on the stack without heap allocation.
inline constexpr int kMaxSegments = 16;

/// Normal-equation blocks of one scale segment, brought up to the current forgetting epoch.
struct SegmentBlocks {
  int segment = 0;
  double weight = 0.0;  ///< sum of the forgetting weights of its pairs
  /// Sum of K_X^T K_X with K_X = [t_B^T (x) I3, I3 - R_A, -t_A] acting on
  /// [vec(R_X); t_X; 1] (column-major vec): the translation rows R_X t_B + (I - R_A) t_X = t_A.
  Matrix13d N_X = Matrix13d::Zero();
  /// Sum of K_Y^T K_Y with K_Y = [t_A^T (x) I3, I3 - R_B, -t_B] acting on [vec(R_Y); t_Y; lambda],
  /// Y = X^-1: the paper's eq. (21) translation rows R_Y t_A + (I - R_B) t_Y = lambda t_B.
  Matrix13d N_Y = Matrix13d::Zero();
};

/// Incremental normal equations of the Kronecker formulation of A X = X B.
///
/// For each pair (A, B) the rotation rows are M vec(R_X) = 0 with M = I9 - R_B (x) R_A in
/// column-major vec, the column-major form of the paper's (I9 - R_a (x) R_b) vec(R_x) = 0,
/// eq. (13) (Andreff, Horaud, Espiau, "On-line Hand-Eye Calibration", 1999). The translation
/// rows are eq. (10)'s lower half, kept in both orientations (SegmentBlocks).
///
/// Invariants: every block is the forgetting-weighted sum of its pairs' contributions,
/// sum_k gamma^(n - k) C_k; adding a pair costs O(1) time and memory (a fixed number of
/// segments, each a fixed-size block). Rotation and translation blocks stay separate so that
/// their relative weight is chosen at solve time and never depends on the length unit.
/// Forgetting is applied lazily per segment: a segment untouched for a while is scaled when
/// it is next read or written, which is exact.
class KroneckerAccumulator {
 public:
  struct Options {
    /// Exponential forgetting factor gamma in (0, 1]; 1 keeps every pair forever.
    double forgetting = 1.0;
    /// Scale segments kept at once, 1 to kMaxSegments; a pair of a new segment beyond this is
    /// refused.
    int max_segments = kMaxSegments;
    /// Throws std::invalid_argument naming the offending field.
    void Validate() const;
  };

  KroneckerAccumulator();
  explicit KroneckerAccumulator(Options options);

  /// Adds one motion pair. Returns false (and changes nothing) when the pair has non-finite
  /// values or would open a segment beyond max_segments.
  bool Add(const MotionPair& pair);

  /// Drops everything accumulated; options are kept.
  void Reset();

  /// Sum of M^T M over pairs (9x9, column-major vec of R_X).
  const Matrix9d& RotationBlock() const { return rotation_; }
  /// Forgetting-weighted sum of omega_A omega_B^T (rotation vectors), Park's M matrix: its
  /// polar factor is a rotation estimate, and it fixes axis signs in the one-axis case.
  const Eigen::Matrix3d& AxisCorrelation() const { return axis_correlation_; }
  /// Blocks of every live segment, each brought to the current epoch, in segment-id order.
  std::vector<SegmentBlocks> Segments() const;
  /// Sum of the segments' blocks (the metric, single-scale view).
  SegmentBlocks Total() const;
  /// Number of live segments, and segment k of them (0 <= k < SegmentCount(), segment-id
  /// order) brought to the current epoch: Segments() without the vector.
  int SegmentCount() const { return static_cast<int>(segments_.size()); }
  SegmentBlocks SegmentAt(int k) const;

  /// Sum of forgetting weights of all pairs (equals PairCount() without forgetting).
  double Weight() const { return weight_; }
  /// Number of pairs added since construction or Reset().
  int64_t PairCount() const { return pair_count_; }
  const Options& options() const { return options_; }

  /// Binary image of the whole state (options included), restored bit-exactly by Deserialize.
  std::string Serialize() const;
  /// Restores a Serialize() image. On failure returns false, sets *error to what is wrong
  /// (bad magic, version, size, checksum, non-finite value) and leaves *this unchanged.
  bool Deserialize(const std::string& bytes, std::string* error);

 private:
  struct Segment {
    int id = 0;
    int64_t epoch = 0;  ///< pair_count_ at which the blocks were last scaled
    double weight = 0.0;
    Matrix13d N_X = Matrix13d::Zero();
    Matrix13d N_Y = Matrix13d::Zero();
  };
  double DecayTo(int64_t from_epoch) const;

  Options options_;
  Matrix9d rotation_ = Matrix9d::Zero();
  Eigen::Matrix3d axis_correlation_ = Eigen::Matrix3d::Zero();
  double weight_ = 0.0;
  int64_t pair_count_ = 0;
  std::vector<Segment> segments_;  // sorted by id; size <= max_segments
};

/// Column-major 9-vector of a 3x3 matrix.
Vector9d VecC(const Eigen::Matrix3d& M);
/// Inverse of VecC.
Eigen::Matrix3d UnvecC(const Vector9d& v);
/// The per-pair rotation rows M = I9 - R_B (x) R_A (column-major vec of R_X).
Matrix9d RotationRows(const Eigen::Matrix3d& R_A, const Eigen::Matrix3d& R_B);

}  // namespace handeye::core
