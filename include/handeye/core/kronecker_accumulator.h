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
/// Pairs come either one by one (Add) or as stations (AddStation), which adds the pairs
/// (i, j) of the new station j with every earlier station i of its segment in O(1) time:
/// the pair terms factor into per-station terms, so fixed-size prefix sums over the earlier
/// stations of each segment suffice. With H_i the hand pose (HandPose) and C_i = T_cam_ref of
/// station i, a pair has A = H_i^-1 H_j and B = C_i C_j^-1, so
///
///   R_A = R_Hi^T R_Hj,  t_A = R_Hi^T (t_Hj - t_Hi),  R_B = R_Ci R_Cj^T,  t_B = t_Ci - R_Ci u_j,
///   u_j = R_Cj^T t_Cj.
///
/// Rotation rows. M^T M = 2 I - K - K^T as K = R_B (x) R_A is orthogonal, and
/// K = (R_Ci (x) R_Hi^T)(R_Cj^T (x) R_Hj) = P_i P_j^T with P_i = R_Ci (x) R_Hi^T. Station j
/// therefore adds 2 m I - S P_j^T - P_j S^T, S = sum_{i<j} P_i over its m earlier stations
/// (all pairs of n stations: n^2 I - S S^T with S over all of them).
///
/// Translation rows, K_X = [t_B^T (x) I3, I3 - R_A, -t_A] on z = [vec(R_X); t_X; 1].
/// K_X^T K_X does not change when K_X is multiplied on the left by the rotation R_Hi, and
///
///   R_Hi K_X z = R_Hi R_X t_Ci + R_Hi t_X + t_Hi  - R_Hj t_X - t_Hj  - R_Hi R_X R_Ci u_j
///              = (a_i + b_j + G_j F_i) z,
///   a_i = [t_Ci^T (x) R_Hi, R_Hi, t_Hi],  b_j = [0, -R_Hj, -t_Hj]           (3x13),
///   F_i = [R_Ci^T (x) R_Hi, 0]  (9x13, vec(R_Hi R_X R_Ci) = F_i z),
///   G_j = -(u_j^T (x) I3) = -sum_c u_jc E_c  (3x9, E_c = e_c^T (x) I3 picks block c).
///
/// Summed over i < j, with F_i^T G_j^T G_j F_i = (R_Ci u_j u_j^T R_Ci^T) (x) I3 (padded):
///
///   sum_i K_X^T K_X = sum a_i^T a_i + m b_j^T b_j + (V_j (x) I3)
///                     + Q_j + Q_j^T,  V_j = unvec((sum R_Ci (x) R_Ci) vec(u_j u_j^T)),
///   Q_j = (sum a_i)^T b_j + [-sum_c u_jc (sum a_i^T E_c F_i) + b_j^T G_j (sum F_i), 0],
///
/// so each segment keeps m, S, sum a_i^T a_i, sum a_i, sum R_Ci (x) R_Ci, the three
/// sum a_i^T E_c F_i and sum F_i (StationSums). The paper's orientation K_Y (Y = X^-1,
/// rows R_Y t_A + (I - R_B) t_Y = lambda t_B) is the same algebra with the hand pose C_i^-1
/// and the camera pose H_i^-1: then A' = C_i C_j^-1 = B and B' = H_i^-1 H_j = A, and the 13th
/// column carries lambda.
///
/// Forgetting counts pairs: each pair added, by Add or AddStation, decays everything added
/// earlier by gamma. The m pairs one station adds are added together (the blocks added
/// earlier decay by gamma^m, none of them decays the others), and the station sums decay on
/// the same clock, so at its addition the pair (i, j) weighs gamma^(p_j - q_i): q_i is the
/// pair count just after station i was added, p_j the pair count when station j arrives. A
/// pair is thus as fresh as its older station, and a station that no longer fits (a camera
/// mount that moved) fades from the pairs of later stations too. With gamma = 1 every weight
/// is 1 and AddStation equals Add(MakePair(setup, s_i, s_j)) for every earlier station i.
///
/// Mixing: the station sums know only stations; a pair given to Add is added to the blocks
/// (and advances the forgetting clock) but never pairs with stations. All stations of one
/// segment must be added with the same Setup.
///
/// Invariants: every block is the forgetting-weighted sum of its pairs' contributions,
/// sum_k gamma^(n - k) w_k C_k; adding a pair or a station costs O(1) time and memory (a
/// fixed number of segments, each a fixed-size block and fixed-size station sums). Rotation
/// and translation blocks stay separate so that their relative weight is chosen at solve time
/// and never depends on the length unit. Forgetting is applied lazily per segment: a segment
/// untouched for a while is scaled when it is next read or written, which is exact.
class KroneckerAccumulator {
 public:
  struct Options {
    /// Exponential forgetting factor gamma in (0, 1] per pair; 1 keeps every pair forever.
    double forgetting = 1.0;
    /// Scale segments kept at once, 1 to kMaxSegments, counted separately for the blocks and
    /// for the station sums; a pair or station of a new segment beyond this is refused.
    int max_segments = kMaxSegments;
    /// Throws std::invalid_argument naming the offending field.
    void Validate() const;
  };

  KroneckerAccumulator();
  explicit KroneckerAccumulator(Options options);

  /// Adds one motion pair. Returns false (and changes nothing) when the pair has non-finite
  /// values or would open a segment beyond max_segments.
  bool Add(const MotionPair& pair);

  /// Adds the pairs (i, station) for every station i added earlier to station.segment, exactly
  /// the blocks of Add(MakePair(setup, s_i, station)) for each of them (see the class comment
  /// for the forgetting weights), in O(1) time whatever the number of earlier stations; the
  /// station then joins the segment's sums. PairCount() grows by the number of earlier
  /// stations m, Weight() by their forgetting-weighted count (m without forgetting).
  /// `setup` decides the hand pose (HandPose) and must be the same for all stations of a
  /// segment. Returns false (and changes nothing) when the station has non-finite values or
  /// would open a segment (of blocks or of station sums) beyond max_segments.
  bool AddStation(const Station& station, Setup setup);

  /// Drops everything accumulated, station sums included; options are kept.
  void Reset();

  /// Sum of M^T M over pairs (9x9, column-major vec of R_X).
  const Matrix9d& RotationBlock() const { return rotation_; }
  /// Blocks of every live segment, each brought to the current epoch, in segment-id order.
  /// A segment appears once it has a pair (a segment's first station opens none).
  std::vector<SegmentBlocks> Segments() const;
  /// Sum of the segments' blocks (the metric, single-scale view).
  SegmentBlocks Total() const;
  /// Number of live segments, and segment k of them (0 <= k < SegmentCount(), segment-id
  /// order) brought to the current epoch: Segments() without the vector.
  int SegmentCount() const { return static_cast<int>(segments_.size()); }
  SegmentBlocks SegmentAt(int k) const;

  /// Sum of forgetting weights of all pairs (equals PairCount() without forgetting).
  double Weight() const { return weight_; }
  /// Number of pairs added since construction or Reset(), by Add and AddStation.
  int64_t PairCount() const { return pair_count_; }
  /// Number of stations added to `segment` by AddStation (0 for an unknown segment).
  int64_t StationCount(int segment) const;
  const Options& options() const { return options_; }

  /// Binary image of the whole state (options and station sums included), restored
  /// bit-exactly by Deserialize.
  std::string Serialize() const;
  /// Restores a Serialize() image. On failure returns false, sets *error to what is wrong
  /// (bad magic, version, size, checksum, non-finite value, inconsistent counts) and leaves
  /// *this unchanged.
  bool Deserialize(const std::string& bytes, std::string* error);

 private:
  using Matrix3x13d = Eigen::Matrix<double, 3, 13>;
  using Matrix13x9d = Eigen::Matrix<double, 13, 9>;

  struct Segment {
    int id = 0;
    int64_t epoch = 0;  ///< pair_count_ at which the blocks were last scaled
    double weight = 0.0;
    Matrix13d N_X = Matrix13d::Zero();
    Matrix13d N_Y = Matrix13d::Zero();
  };

  /// Forgetting-weighted sums over the stations of one segment for one orientation of the
  /// translation rows, with hand poses H_i and camera poses C_i (class comment).
  struct TranslationSums {
    Matrix13d aa = Matrix13d::Zero();                          ///< sum a_i^T a_i
    Matrix3x13d a = Matrix3x13d::Zero();                       ///< sum a_i
    Matrix9d cc = Matrix9d::Zero();                            ///< sum R_Ci (x) R_Ci
    Matrix13x9d aef[3] = {Matrix13x9d::Zero(), Matrix13x9d::Zero(),
                          Matrix13x9d::Zero()};                ///< sum a_i^T E_c F_i
    Matrix9d f = Matrix9d::Zero();                             ///< sum R_Ci^T (x) R_Hi
    /// Adds station (H, C) with weight 1.
    void Add(const Eigen::Isometry3d& H, const Eigen::Isometry3d& C);
    /// sum_i K^T K over the pairs (i, j) of the stations summed here (total weight `weight`)
    /// with station j = (H_j, C_j).
    Matrix13d PairBlock(const Eigen::Isometry3d& H_j, const Eigen::Isometry3d& C_j,
                        double weight) const;
    /// Calls visit(m) on every matrix member, in serialisation order.
    template <typename Self, typename Visit>
    static void ForEachMatrix(Self& self, Visit&& visit) {
      visit(self.aa);
      visit(self.a);
      visit(self.cc);
      for (auto& m : self.aef) visit(m);
      visit(self.f);
    }
  };

  struct StationSums {
    int id = 0;
    int64_t epoch = 0;     ///< pair_count_ at which the sums were last scaled
    int64_t stations = 0;  ///< stations summed
    double weight = 0.0;   ///< their forgetting-weighted count
    Matrix9d P = Matrix9d::Zero();  ///< sum R_Ci (x) R_Hi^T
    TranslationSums X;     ///< hand H_i, camera C_i
    TranslationSums Y;     ///< hand C_i^-1, camera H_i^-1
    /// Calls visit(m) on every matrix member (P, then X's, then Y's), in serialisation order.
    template <typename Visit>
    void ForEachMatrix(Visit&& visit) {
      visit(P);
      TranslationSums::ForEachMatrix(X, visit);
      TranslationSums::ForEachMatrix(Y, visit);
    }
    template <typename Visit>
    void ForEachMatrix(Visit&& visit) const {
      visit(P);
      TranslationSums::ForEachMatrix(X, visit);
      TranslationSums::ForEachMatrix(Y, visit);
    }
  };

  double DecayTo(int64_t from_epoch) const;
  /// The segment `id`, opened (empty, at the current epoch) if absent; end() when it is
  /// absent and no segment is free.
  std::vector<Segment>::iterator FindOrOpenSegment(int id);
  /// Advances the forgetting clock by `pairs` pairs of total weight `weight` added to `seg`
  /// (which is brought to the new epoch first).
  void AdvanceClock(int64_t pairs, double weight, Segment* seg);

  Options options_;
  Matrix9d rotation_ = Matrix9d::Zero();
  double weight_ = 0.0;
  int64_t pair_count_ = 0;
  std::vector<Segment> segments_;       // sorted by id; size <= max_segments
  std::vector<StationSums> stations_;   // sorted by id; size <= max_segments
};

/// Column-major 9-vector of a 3x3 matrix.
Vector9d VecC(const Eigen::Matrix3d& M);
/// Inverse of VecC.
Eigen::Matrix3d UnvecC(const Vector9d& v);
/// The per-pair rotation rows M = I9 - R_B (x) R_A (column-major vec of R_X).
Matrix9d RotationRows(const Eigen::Matrix3d& R_A, const Eigen::Matrix3d& R_B);

}  // namespace handeye::core
