#include "handeye/vision/reconstruction.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

#include "handeye/core/lie.h"
#include "pnp.h"

namespace handeye::vision {
namespace {

constexpr double kDeg = M_PI / 180.0;
// Gauss-Newton steps of a point against its keyframes.
constexpr int kPointIterations = 5;
// A first pair whose matches a rotation alone explains to within this fraction of
// min_init_parallax_deg (median) has no baseline to start from.
constexpr double kMinBaselineFraction = 0.25;
// A segment's first pair: keyframe k and one of the next this many.
constexpr int kMaxInitialSpan = 4;
// Bundle-adjustment iterations after each keyframe is added.
constexpr int kRoundsPerKeyframe = 3;
// The PnP RANSAC of a new keyframe accepts this many times inlier_px: its points are not yet
// refined with it; the refinement then keeps those within inlier_px.
constexpr double kPnpThresholdFactor = 2.0;
// A reduced camera system with its scale fixed whose reciprocal condition number is below
// this has more than the scale undetermined: PoseCovariance gives none.
constexpr double kMinReciprocalCondition = 1e-10;
// An observation of a point at less than this fraction of its largest depth in the segment's
// keyframes is not used (Collect), and a point triangulated so is not taken (Good).
constexpr double kMinDepthRatio = 1e-3;

// A keyframe's tracks as undistorted normalised coordinates (the unit-z plane), by track id.
using Observations = std::unordered_map<int64_t, Eigen::Vector2d>;

Eigen::Vector2d ProjectNormalised(const Eigen::Isometry3d& T_cam_world, const Eigen::Vector3d& p) {
  const Eigen::Vector3d c = T_cam_world * p;
  return c.head<2>() / c.z();
}

double Depth(const Eigen::Isometry3d& T_cam_world, const Eigen::Vector3d& p) { return (T_cam_world * p).z(); }

// The angle between the rays from the two camera centres to p.
double Parallax(const Eigen::Isometry3d& T_a, const Eigen::Isometry3d& T_b, const Eigen::Vector3d& p) {
  const Eigen::Vector3d ca = T_a.inverse().translation(), cb = T_b.inverse().translation();
  const Eigen::Vector3d ra = (p - ca).normalized(), rb = (p - cb).normalized();
  return std::acos(std::clamp(ra.dot(rb), -1.0, 1.0));
}

// Linear triangulation (DLT) from two or more views, then Gauss-Newton on the normalised
// reprojection error. nullopt when the system is degenerate.
std::optional<Eigen::Vector3d> Triangulate(const std::vector<const Eigen::Isometry3d*>& poses,
                                           const std::vector<Eigen::Vector2d>& xs) {
  const int n = static_cast<int>(poses.size());
  Eigen::MatrixXd A(2 * n, 4);
  for (int k = 0; k < n; ++k) {
    const Eigen::Matrix<double, 3, 4> P = poses[static_cast<size_t>(k)]->matrix().topRows<3>();
    A.row(2 * k) = xs[static_cast<size_t>(k)].x() * P.row(2) - P.row(0);
    A.row(2 * k + 1) = xs[static_cast<size_t>(k)].y() * P.row(2) - P.row(1);
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  if (!(std::abs(h(3)) > 1e-12)) return std::nullopt;
  Eigen::Vector3d p = h.head<3>() / h(3);
  for (int it = 0; it < kPointIterations; ++it) {
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (int k = 0; k < n; ++k) {
      const Eigen::Isometry3d& T = *poses[static_cast<size_t>(k)];
      const Eigen::Vector3d c = T * p;
      if (!(c.z() > 1e-9)) return std::nullopt;
      Eigen::Matrix<double, 2, 3> J;
      J << 1.0 / c.z(), 0.0, -c.x() / (c.z() * c.z()), 0.0, 1.0 / c.z(), -c.y() / (c.z() * c.z());
      const Eigen::Matrix<double, 2, 3> Jp = J * T.linear();
      const Eigen::Vector2d r = c.head<2>() / c.z() - xs[static_cast<size_t>(k)];
      H += Jp.transpose() * Jp;
      g += Jp.transpose() * r;
    }
    const Eigen::Vector3d step = H.ldlt().solve(-g);
    if (!step.allFinite()) return std::nullopt;
    p += step;
    if (step.norm() < 1e-12 * (1.0 + p.norm())) break;
  }
  return p;
}

// The median angle between the rays of b and those of a turned by the rotation that fits them
// best (Kabsch): what is left of the matches once a pure rotation has explained what it can,
// which only a baseline leaves (parallax).
double RotationOnlyResidual(const std::vector<cv::Point2d>& pa, const std::vector<cv::Point2d>& pb) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  std::vector<Eigen::Vector3d> ra, rb;
  for (size_t i = 0; i < pa.size(); ++i) {
    ra.push_back(Eigen::Vector3d(pa[i].x, pa[i].y, 1.0).normalized());
    rb.push_back(Eigen::Vector3d(pb[i].x, pb[i].y, 1.0).normalized());
    H += rb.back() * ra.back().transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  std::vector<double> angles;
  for (size_t i = 0; i < ra.size(); ++i) angles.push_back(std::acos(std::clamp((R * ra[i]).dot(rb[i]), -1.0, 1.0)));
  std::nth_element(angles.begin(), angles.begin() + static_cast<long>(angles.size() / 2), angles.end());
  return angles[angles.size() / 2];
}

struct Segment {
  int id = -1;
  std::vector<int> keyframes;  // indices, ascending
  std::map<int64_t, Eigen::Vector3d> points;
};

}  // namespace

struct IncrementalReconstruction::Impl {
  Impl(const CameraModel& camera, const ReconstructionOptions& options)
      : camera_(camera), options_(options), f_(0.5 * (camera.fx + camera.fy)) {}

  // A keyframe's observations and result entry, by keyframe index (first_ and later).
  Observations& ObsOf(int kf) { return obs_[static_cast<size_t>(kf - first_)]; }
  const Observations& ObsOf(int kf) const { return obs_[static_cast<size_t>(kf - first_)]; }
  KeyframePose& Entry(int kf) { return out_.keyframes[static_cast<size_t>(kf - first_)]; }

  int Add(const std::vector<Track>& tracks) {
    const int n = AddTracks(tracks);
    Forget();
    return n;
  }

  // Keeps at most max_keyframes (0: all): the oldest keyframe's observations, result entry
  // and pose go, with the structure points that no later keyframe sees (a track is seen by
  // one run of keyframes).
  void Forget() {
    if (options_.max_keyframes == 0) return;
    while (static_cast<int>(obs_.size()) > options_.max_keyframes) {
      const int k = first_;
      pending_.erase(std::remove(pending_.begin(), pending_.end(), k), pending_.end());
      if (tried_from_ == k) tried_from_ = -1;
      if (open_ && !seg_.keyframes.empty() && seg_.keyframes.front() == k) {
        seg_.keyframes.erase(seg_.keyframes.begin());
        const Observations& next = ObsOf(k + 1);
        for (const auto& entry : ObsOf(k)) {
          if (!next.count(entry.first)) seg_.points.erase(entry.first);
        }
      }
      ForgetCovariance(k);
      poses_.erase(k);
      obs_.pop_front();
      out_.keyframes.erase(out_.keyframes.begin());
      out_.first_keyframe = ++first_;
    }
  }

  int AddTracks(const std::vector<Track>& tracks) {
    const int n = first_ + static_cast<int>(obs_.size());
    Observations& o = obs_.emplace_back();
    for (const Track& t : tracks) o[t.id] = Unproject(camera_, t.pixel).head<2>();
    out_.keyframes.emplace_back();
    Next(n);
    return n;
  }

  // Keyframe n extends the open segment, or waits to start one.
  void Next(int n) {
    if (open_) {
      std::string why;
      if (AddKeyframe(n, &seg_, &why)) {
        // The new view improves the points (and the points the poses) before the next PnP.
        Refine(&seg_, kRoundsPerKeyframe, options_.window_keyframes);
        Publish(options_.window_keyframes);
        return;
      }
      reason_ = "keyframe " + std::to_string(n) + " could not be posed: " + why;
      Entry(n).message = reason_;
      Close();
    }
    pending_.push_back(n);
    TryStart(n);
  }

  void Finish() {
    if (open_) {
      Refine(&seg_, options_.refinement_rounds, 0);
      Publish(0);
      StoreCovariance(seg_);
    }
    for (const int k : pending_) {
      std::string& message = Entry(k).message;
      if (message.empty()) message = "no segment starts here: no later keyframe to pair it with";
    }
  }

  void UpdateCovariance() {
    if (open_) StoreCovariance(seg_);
  }

  // A segment from the pending keyframes: the earliest one and the nearest later one (within
  // kMaxInitialSpan) that give enough points with enough parallax (keyframes on a moving arm
  // may be too close together), tried as the keyframes arrive; a keyframe that can start no
  // segment is left out.
  void TryStart(int newest) {
    while (!pending_.empty()) {
      const int a = pending_.front();
      // The pairs (a, b) not tried yet: all of them when a has just become the earliest.
      const bool fresh = a != tried_from_;
      tried_from_ = a;
      for (const int b : pending_) {
        if (b == a || (!fresh && b != newest) || b > a + kMaxInitialSpan) continue;
        Segment seg;
        if (Initialise(a, b, &seg, &why_not_)) {
          // The keyframes after the pair that were waiting go on from the new segment.
          std::vector<int> later;
          for (const int j : pending_) {
            if (j > b) later.push_back(j);
          }
          Open(std::move(seg), b);
          for (const int j : later) Next(j);
          return;
        }
        Entry(a).message = "no segment starts here: " + why_not_;
      }
      if (newest < a + kMaxInitialSpan) return;  // later keyframes may still pair with a
      // The first keyframe that could not start one, unless the last segment's end is why.
      if (reason_.empty()) reason_ = "keyframe " + std::to_string(a) + " could not start one: " + why_not_;
      pending_.erase(pending_.begin());
    }
  }

  // The segment started by keyframes (a, b), with the pending keyframes between them posed
  // against the pair (or left out: the segment goes on).
  void Open(Segment seg, int b) {
    seg.id = out_.segments++;
    out_.segment_reasons.push_back(reason_.empty() ? "first keyframes" : reason_);
    reason_.clear();
    seg_ = std::move(seg);
    open_ = true;
    std::string why;
    for (const int j : pending_) {
      if (j == seg_.keyframes[0] || j >= b) continue;
      if (!AddKeyframe(j, &seg_, &why)) {
        Entry(j).message = "not posed inside the first pair: " + why;
      }
    }
    std::sort(seg_.keyframes.begin(), seg_.keyframes.end());
    pending_.clear();
    tried_from_ = -1;
    Refine(&seg_, kRoundsPerKeyframe, options_.window_keyframes);
    Publish(0);
  }

  // The open segment ends: bundle-adjusted whole, its points counted.
  void Close() {
    Refine(&seg_, options_.refinement_rounds, 0);
    Publish(0);
    StoreCovariance(seg_);
    closed_points_ += static_cast<int>(seg_.points.size());
    seg_ = Segment{};
    open_ = false;
  }

  // The open segment's poses into the result; the newest `scored` keyframes (0: all) scored.
  void Publish(int scored) {
    out_.points = closed_points_ + static_cast<int>(seg_.points.size());
    const size_t count = seg_.keyframes.size();
    const size_t from = scored > 0 && count > static_cast<size_t>(scored) ? count - static_cast<size_t>(scored) : 0;
    for (size_t c = 0; c < count; ++c) {
      const int kf = seg_.keyframes[c];
      KeyframePose& p = Entry(kf);
      p.posed = true;
      p.segment = seg_.id;
      p.message.clear();
      p.T_cam_world = poses_.at(kf);
      if (c >= from) Score(kf, seg_, &p);
    }
  }

  double InlierNormalised() const { return options_.inlier_px / f_; }

  // The essential matrix between keyframes a and b, the relative pose, the first points.
  bool Initialise(int a, int b, Segment* seg, std::string* why) {
    std::vector<cv::Point2d> pa, pb;
    std::vector<int64_t> ids;
    for (const auto& [id, x] : ObsOf(a)) {
      const auto it = ObsOf(b).find(id);
      if (it == ObsOf(b).end()) continue;
      pa.emplace_back(x.x(), x.y());
      pb.emplace_back(it->second.x(), it->second.y());
      ids.push_back(id);
    }
    if (static_cast<int>(ids.size()) < options_.min_init_points) {
      *why = std::to_string(ids.size()) + " tracks shared with the next keyframe (need " +
             std::to_string(options_.min_init_points) + ")";
      return false;
    }
    // Two views from one place fit a rotation alone, and the essential matrix of such a pair
    // is noise (its twisted-pair solution even passes the cheirality and parallax checks).
    const double rotation_only = RotationOnlyResidual(pa, pb);
    if (rotation_only < kMinBaselineFraction * options_.min_init_parallax_deg * kDeg) {
      *why = "the views are from one place (a rotation alone explains them to " +
             std::to_string(rotation_only / kDeg) + " deg)";
      return false;
    }
    cv::Mat mask;
    const cv::Mat E = cv::findEssentialMat(pa, pb, 1.0, cv::Point2d(0, 0), cv::RANSAC, 0.999,
                                           InlierNormalised(), mask);
    if (E.rows != 3 || E.cols != 3) {
      *why = "no essential matrix";
      return false;
    }
    cv::Mat R, t;
    cv::recoverPose(E, pa, pb, R, t, 1.0, cv::Point2d(0, 0), mask);
    Eigen::Matrix3d Re;
    Eigen::Vector3d te;
    cv::cv2eigen(R, Re);
    cv::cv2eigen(t, te);
    Eigen::Isometry3d Ta = Eigen::Isometry3d::Identity(), Tb = Eigen::Isometry3d::Identity();
    Tb.linear() = Re;
    Tb.translation() = te.normalized();
    poses_[a] = Ta;
    poses_[b] = Tb;
    seg->keyframes = {a, b};
    std::vector<double> parallax;
    for (size_t i = 0; i < ids.size(); ++i) {
      if (!mask.at<uchar>(static_cast<int>(i))) continue;
      const std::optional<Eigen::Vector3d> p = Triangulate({&poses_[a], &poses_[b]},
                                                           {Eigen::Vector2d(pa[i].x, pa[i].y), Eigen::Vector2d(pb[i].x, pb[i].y)});
      if (!p || !Good(*p, {a, b}, ids[i])) continue;
      const double angle = Parallax(Ta, Tb, *p);
      if (angle < options_.min_point_parallax_deg * kDeg) continue;
      seg->points[ids[i]] = *p;
      parallax.push_back(angle);
    }
    if (static_cast<int>(seg->points.size()) < options_.min_init_points) {
      *why = std::to_string(seg->points.size()) + " points triangulated (need " +
             std::to_string(options_.min_init_points) + ")";
      return false;
    }
    std::nth_element(parallax.begin(), parallax.begin() + static_cast<long>(parallax.size() / 2), parallax.end());
    if (parallax[parallax.size() / 2] < options_.min_init_parallax_deg * kDeg) {
      *why = "median parallax " + std::to_string(parallax[parallax.size() / 2] / kDeg) + " deg (need " +
             std::to_string(options_.min_init_parallax_deg) + ")";
      return false;
    }
    return true;
  }

  // In front of every camera, within the inlier threshold in each, and at no less than
  // kMinDepthRatio of its largest depth in any (the rule Collect applies to observations).
  bool Good(const Eigen::Vector3d& p, const std::vector<int>& kfs, int64_t id) const {
    double nearest = std::numeric_limits<double>::infinity();
    double deepest = 0.0;
    for (int kf : kfs) {
      const Eigen::Isometry3d& T = poses_.at(kf);
      const double depth = Depth(T, p);
      if (!(depth > 0.0)) return false;
      nearest = std::min(nearest, depth);
      deepest = std::max(deepest, depth);
      const auto it = ObsOf(kf).find(id);
      if (it == ObsOf(kf).end()) continue;
      if ((ProjectNormalised(T, p) - it->second).norm() > InlierNormalised()) return false;
    }
    return nearest >= kMinDepthRatio * deepest;
  }

  // PnP with RANSAC on the segment's points keyframe j sees, refined on the inliers; then the
  // new points it shares with the segment's keyframes.
  bool AddKeyframe(int j, Segment* seg, std::string* why) {
    std::vector<cv::Point3d> object;
    std::vector<cv::Point2d> image;
    for (const auto& [id, x] : ObsOf(j)) {
      const auto it = seg->points.find(id);
      if (it == seg->points.end()) continue;
      object.emplace_back(it->second.x(), it->second.y(), it->second.z());
      image.emplace_back(x.x(), x.y());
    }
    if (static_cast<int>(object.size()) < options_.min_pose_inliers) {
      *why = std::to_string(object.size()) + " structure points seen (need " +
             std::to_string(options_.min_pose_inliers) + ")";
      return false;
    }
    const cv::Mat K = cv::Mat::eye(3, 3, CV_64F);
    cv::Mat rvec, tvec;
    std::vector<int> inliers;
    if (!cv::solvePnPRansac(object, image, K, cv::noArray(), rvec, tvec, false, 200, static_cast<float>(kPnpThresholdFactor * InlierNormalised()),
                            0.999, inliers, cv::SOLVEPNP_EPNP) ||
        static_cast<int>(inliers.size()) < options_.min_pose_inliers) {
      *why = std::to_string(inliers.size()) + " PnP inliers of " + std::to_string(object.size()) +
             " (need " + std::to_string(options_.min_pose_inliers) + ")";
      return false;
    }
    std::vector<cv::Point3d> in_object;
    std::vector<cv::Point2d> in_image;
    for (int i : inliers) {
      in_object.push_back(object[static_cast<size_t>(i)]);
      in_image.push_back(image[static_cast<size_t>(i)]);
    }
    cv::solvePnP(in_object, in_image, K, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
    poses_[j] = detail::ToIsometry(rvec, tvec);
    seg->keyframes.push_back(j);
    // New points: against the earliest keyframe of the segment that saw them.
    for (const auto& [id, x] : ObsOf(j)) {
      if (seg->points.count(id)) continue;
      for (int kf : seg->keyframes) {
        if (kf == j) break;
        const auto it = ObsOf(kf).find(id);
        if (it == ObsOf(kf).end()) continue;
        const std::optional<Eigen::Vector3d> p = Triangulate({&poses_[kf], &poses_[j]}, {it->second, x});
        if (p && Good(*p, {kf, j}, id) &&
            Parallax(poses_[kf], poses_[j], *p) >= options_.min_point_parallax_deg * kDeg) {
          seg->points[id] = *p;
        }
        break;
      }
    }
    return true;
  }

  // What a bundle adjustment of a segment works on: the observations within inlier_px (at
  // the start, fixed during the adjustment) of the points the moving keyframes see, by
  // keyframe (cam, an index into the segment's keyframes; those before free_from are held)
  // and point, grouped by point.
  struct Obs {
    int cam;
    int point;
    Eigen::Vector2d x;
  };
  struct Adjustment {
    int cams = 0;
    int free_from = 1;
    std::vector<int64_t> point_ids;
    std::vector<Eigen::Vector3d> points;
    std::vector<Obs> obs;
    std::vector<Eigen::Isometry3d> T;  // the segment's keyframe poses
  };
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Mat63 = Eigen::Matrix<double, 6, 3>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  // The Gauss-Newton blocks of an adjustment: per moving keyframe U and gc, per point V and
  // gp, per observation of a moving keyframe W (its camera-point block). Left perturbation
  // Exp([w; v]) T of each pose.
  struct Blocks {
    std::vector<Mat6> U;
    std::vector<Vec6> gc;
    std::vector<Eigen::Matrix3d> V;
    std::vector<Eigen::Vector3d> gp;
    std::vector<Mat63> W;
  };

  // The newest `window` keyframe poses (0, or a segment that short: every pose but the first)
  // move, with every point they see that is seen at least twice; the older keyframes'
  // observations of those points count, their poses held.
  Adjustment Collect(const Segment& seg, int window) const {
    Adjustment a;
    const int cams = static_cast<int>(seg.keyframes.size());
    a.cams = cams;
    a.free_from = window > 0 && cams - window > 1 ? cams - window : 1;
    // The points the moving keyframes see. A track is seen by one run of keyframes (its id is
    // never reused), so a window's points are found from its keyframes and their other
    // observations by walking back from the newest keyframe.
    std::vector<int64_t> candidates;
    if (a.free_from == 1) {
      for (const auto& entry : seg.points) candidates.push_back(entry.first);
    } else {
      for (int c = a.free_from; c < cams; ++c) {
        for (const auto& entry : ObsOf(seg.keyframes[static_cast<size_t>(c)])) {
          if (seg.points.count(entry.first)) candidates.push_back(entry.first);
        }
      }
      std::sort(candidates.begin(), candidates.end());
      candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
    }
    std::vector<Obs> mine;
    std::vector<double> depths;
    for (const int64_t id : candidates) {
      const Eigen::Vector3d& p = seg.points.at(id);
      mine.clear();
      depths.clear();
      bool seen = false;
      for (int c = cams - 1; c >= 0; --c) {
        const int kf = seg.keyframes[static_cast<size_t>(c)];
        const auto o = ObsOf(kf).find(id);
        if (o == ObsOf(kf).end()) {
          if (seen && a.free_from > 1) break;  // before the run of keyframes that saw it
          continue;
        }
        seen = true;
        const Eigen::Isometry3d& T = poses_.at(kf);
        const double depth = Depth(T, p);
        if (!(depth > 0.0) || (ProjectNormalised(T, p) - o->second).norm() > InlierNormalised()) continue;
        mine.push_back({c, static_cast<int>(a.points.size()), o->second});
        depths.push_back(depth);
      }
      // No real point is a thousand times nearer one keyframe than another (the arm moves the
      // camera centimetres): such an observation is a false point that a keyframe's centre
      // came close to, and its Jacobian (1 / depth) would swamp the adjustment and its
      // covariance.
      const double deepest = depths.empty() ? 0.0 : *std::max_element(depths.begin(), depths.end());
      size_t kept = 0;
      for (size_t k = 0; k < mine.size(); ++k) {
        if (depths[k] >= kMinDepthRatio * deepest) mine[kept++] = mine[k];
      }
      mine.resize(kept);
      if (mine.size() < 2) continue;
      a.point_ids.push_back(id);
      a.points.push_back(p);
      a.obs.insert(a.obs.end(), mine.rbegin(), mine.rend());
    }
    a.T.resize(static_cast<size_t>(cams));
    for (int c = 0; c < cams; ++c) a.T[static_cast<size_t>(c)] = poses_.at(seg.keyframes[static_cast<size_t>(c)]);
    return a;
  }

  // Sum of squared normalised reprojection errors; infinite when a point is behind a camera.
  static double Cost(const Adjustment& a, const std::vector<Eigen::Isometry3d>& poses,
                     const std::vector<Eigen::Vector3d>& pts) {
    double cost = 0.0;
    for (const Obs& o : a.obs) {
      const Eigen::Vector3d c = poses[static_cast<size_t>(o.cam)] * pts[static_cast<size_t>(o.point)];
      if (!(c.z() > 0.0)) return std::numeric_limits<double>::infinity();
      cost += (c.head<2>() / c.z() - o.x).squaredNorm();
    }
    return cost;
  }

  // One observation's residual (normalised coordinates) and its Jacobians in the pose (left
  // perturbation Exp([w; v]) T) and the point.
  struct ObservationJacobian {
    Eigen::Vector2d r;
    Eigen::Matrix<double, 2, 6> Jc;
    Eigen::Matrix<double, 2, 3> Jp;
  };
  static ObservationJacobian Jacobian(const Adjustment& a, const Obs& o) {
    const Eigen::Isometry3d& Tc = a.T[static_cast<size_t>(o.cam)];
    const Eigen::Vector3d c = Tc * a.points[static_cast<size_t>(o.point)];
    Eigen::Matrix<double, 2, 3> Jpi;
    Jpi << 1.0 / c.z(), 0.0, -c.x() / (c.z() * c.z()), 0.0, 1.0 / c.z(), -c.y() / (c.z() * c.z());
    Eigen::Matrix<double, 3, 6> dc;
    dc.leftCols<3>() = -core::Hat(c);
    dc.rightCols<3>().setIdentity();
    return {c.head<2>() / c.z() - o.x, Jpi * dc, Jpi * Tc.linear()};
  }

  static void Linearise(const Adjustment& a, Blocks* g) {
    g->U.assign(static_cast<size_t>(a.cams), Mat6::Zero());
    g->gc.assign(static_cast<size_t>(a.cams), Vec6::Zero());
    g->V.assign(a.points.size(), Eigen::Matrix3d::Zero());
    g->gp.assign(a.points.size(), Eigen::Vector3d::Zero());
    g->W.resize(a.obs.size());
    for (size_t k = 0; k < a.obs.size(); ++k) {
      const Obs& o = a.obs[k];
      const ObservationJacobian j = Jacobian(a, o);
      g->V[static_cast<size_t>(o.point)] += j.Jp.transpose() * j.Jp;
      g->gp[static_cast<size_t>(o.point)] += j.Jp.transpose() * j.r;
      if (o.cam >= a.free_from) {
        g->U[static_cast<size_t>(o.cam)] += j.Jc.transpose() * j.Jc;
        g->gc[static_cast<size_t>(o.cam)] += j.Jc.transpose() * j.r;
        g->W[k] = j.Jc.transpose() * j.Jp;
      }
    }
  }

  // The track-clustered sandwich's factor: one column per point, P g, with g the point's
  // reduced gradient over the moving keyframes (each observation's Jc^T r, less its share
  // W V^-1 gp of the point's own gradient, which vanishes at the optimum) and P the bread
  // (here S^+), so that the sandwich P (sum of g g^T) P is U U^T and the errors of one track
  // may be correlated across its keyframes. Undamped blocks g and Vinv. U U^T costs
  // rows^2 points, against twice rows^3 for P M P with M formed.
  static Eigen::MatrixXd TrackSpread(const Adjustment& a, const Blocks& g, const std::vector<Eigen::Matrix3d>& Vinv,
                                     const Eigen::MatrixXd& P) {
    Eigen::MatrixXd U = Eigen::MatrixXd::Zero(P.rows(), static_cast<Eigen::Index>(a.points.size()));
    for (size_t s = 0; s < a.obs.size();) {
      size_t e = s;
      while (e < a.obs.size() && a.obs[e].point == a.obs[s].point) ++e;
      const size_t i = static_cast<size_t>(a.obs[s].point);
      const Eigen::Vector3d shared = Vinv[i] * g.gp[i];
      for (size_t k = s; k < e; ++k) {
        const Obs& o = a.obs[k];
        if (o.cam < a.free_from) continue;
        const ObservationJacobian j = Jacobian(a, o);
        const Vec6 gk = j.Jc.transpose() * j.r - g.W[k] * shared;
        U.col(static_cast<Eigen::Index>(i)).noalias() += P.middleCols<6>(6 * (o.cam - a.free_from)) * gk;
      }
      s = e;
    }
    return U;
  }

  // The reduced camera system S dc = b over the moving keyframes (the points eliminated: the
  // Schur complement), with the diagonals damped by 1 + lambda; Vinv the damped point blocks'
  // inverses.
  static Eigen::MatrixXd Reduce(const Adjustment& a, const Blocks& g, double lambda, Eigen::VectorXd* b,
                                std::vector<Eigen::Matrix3d>* Vinv) {
    const int unknown = a.cams - a.free_from;
    Eigen::MatrixXd S = Eigen::MatrixXd::Zero(6 * unknown, 6 * unknown);
    *b = Eigen::VectorXd::Zero(6 * unknown);
    for (int c = a.free_from; c < a.cams; ++c) {
      Mat6 Uc = g.U[static_cast<size_t>(c)];
      Uc.diagonal() *= 1.0 + lambda;
      S.block<6, 6>(6 * (c - a.free_from), 6 * (c - a.free_from)) += Uc;
      b->segment<6>(6 * (c - a.free_from)) -= g.gc[static_cast<size_t>(c)];
    }
    Vinv->resize(a.points.size());
    for (size_t i = 0; i < a.points.size(); ++i) {
      Eigen::Matrix3d Vi = g.V[i];
      Vi.diagonal() *= 1.0 + lambda;
      (*Vinv)[i] = Vi.inverse();
    }
    for (size_t s = 0; s < a.obs.size();) {
      size_t e = s;
      while (e < a.obs.size() && a.obs[e].point == a.obs[s].point) ++e;
      const size_t i = static_cast<size_t>(a.obs[s].point);
      for (size_t k = s; k < e; ++k) {
        if (a.obs[k].cam < a.free_from) continue;
        const Mat63 WV = g.W[k] * (*Vinv)[i];
        const int ck = 6 * (a.obs[k].cam - a.free_from);
        b->segment<6>(ck) += WV * g.gp[i];
        // S is symmetric: each pair of the point's cameras once.
        S.block<6, 6>(ck, ck).noalias() -= WV * g.W[k].transpose();
        for (size_t l = k + 1; l < e; ++l) {
          if (a.obs[l].cam < a.free_from) continue;
          const int cl = 6 * (a.obs[l].cam - a.free_from);
          const Mat6 block = WV * g.W[l].transpose();
          S.block<6, 6>(ck, cl) -= block;
          S.block<6, 6>(cl, ck) -= block.transpose();
        }
      }
      s = e;
    }
    return S;
  }

  // Bundle adjustment of the segment: Levenberg-Marquardt on the normalised reprojection
  // errors of the observations Collect picks, with the points eliminated (Reduce: the reduced
  // system has one 6x6 block per moving keyframe). Then, when every pose but the first moved,
  // the gauge is restored (the first keyframe's camera is the world, the first two a unit
  // apart); otherwise the held poses keep it. Points with fewer than two inlier observations
  // are left as they are.
  void Refine(Segment* seg, int iterations, int window) {
    if (iterations <= 0 || seg->keyframes.size() < 2) return;
    Adjustment a = Collect(*seg, window);
    double cost = Cost(a, a.T, a.points);
    double lambda = 1e-3;
    Blocks g;
    Eigen::VectorXd b;
    std::vector<Eigen::Matrix3d> Vinv;
    for (int it = 0; it < iterations; ++it) {
      Linearise(a, &g);
      bool accepted = false;
      for (int attempt = 0; attempt < 10 && !accepted; ++attempt) {
        const Eigen::MatrixXd S = Reduce(a, g, lambda, &b, &Vinv);
        const Eigen::VectorXd dc = S.ldlt().solve(b);
        if (!dc.allFinite()) {
          lambda *= 10.0;
          continue;
        }
        std::vector<Eigen::Isometry3d> T_new = a.T;
        for (int c = a.free_from; c < a.cams; ++c) {
          const Vec6 d = dc.segment<6>(6 * (c - a.free_from));
          Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
          step.linear() = core::ExpSO3(d.head<3>());
          step.translation() = d.tail<3>();
          T_new[static_cast<size_t>(c)] = step * a.T[static_cast<size_t>(c)];
        }
        std::vector<Eigen::Vector3d> points_new = a.points;
        std::vector<Eigen::Vector3d> rhs = g.gp;
        for (Eigen::Vector3d& v : rhs) v = -v;
        for (size_t k = 0; k < a.obs.size(); ++k) {
          if (a.obs[k].cam >= a.free_from) {
            rhs[static_cast<size_t>(a.obs[k].point)] -= g.W[k].transpose() * dc.segment<6>(6 * (a.obs[k].cam - a.free_from));
          }
        }
        for (size_t i = 0; i < a.points.size(); ++i) points_new[i] += Vinv[i] * rhs[i];
        const double new_cost = Cost(a, T_new, points_new);
        if (new_cost < cost) {
          accepted = true;
          const bool converged = cost - new_cost < 1e-10 * cost;
          a.T.swap(T_new);
          a.points.swap(points_new);
          cost = new_cost;
          lambda = std::max(1e-9, lambda * 0.3);
          if (converged) it = iterations;
        } else {
          lambda *= 10.0;
        }
      }
      if (!accepted) break;
    }
    for (int c = a.free_from; c < a.cams; ++c) poses_[seg->keyframes[static_cast<size_t>(c)]] = a.T[static_cast<size_t>(c)];
    for (size_t i = 0; i < a.points.size(); ++i) seg->points[a.point_ids[i]] = a.points[i];
    if (a.free_from == 1) Gauge(seg);
  }

  // The segment's PoseCovariance (see the header) at its current poses, from S, the undamped
  // reduced camera system of the whole-segment adjustment (the first keyframe held), and S^+
  // its pseudo-inverse without the scale direction: the track-clustered sandwich plus a floor
  // of sigma^2 S^+ (below), sigma^2 the residuals' variance per normalised coordinate; then
  // from the adjustment's left perturbation Exp([w; v]) T to (R Exp(R^T w), t + v - [t]x w). S is exactly singular along the scale direction n (the
  // world scaled about the held camera: w = 0, v_c the translation of T_c T_0^-1, the points
  // with it), so S^+ = (S + a n n^T)^-1 - n n^T / a for unit n and any a > 0: one Cholesky
  // factorisation, not an eigen-decomposition (ten times faster at the daemon's 200
  // keyframes).
  PoseCovariance Covariance(const Segment& seg) const {
    PoseCovariance out;
    out.segment = seg.id;
    out.keyframes = seg.keyframes;
    const int cams = static_cast<int>(seg.keyframes.size());
    if (cams < 2) return out;
    const Adjustment a = Collect(seg, 0);
    const int unknowns = 6 * (cams - 1) - 1 + 3 * static_cast<int>(a.points.size());
    const int dof = 2 * static_cast<int>(a.obs.size()) - unknowns;
    if (dof <= 0) return out;
    const double variance = Cost(a, a.T, a.points) / dof;
    Blocks g;
    Linearise(a, &g);
    Eigen::VectorXd b;
    std::vector<Eigen::Matrix3d> Vinv;
    Eigen::MatrixXd S = Reduce(a, g, 0.0, &b, &Vinv);
    if (!S.allFinite()) return out;
    Eigen::VectorXd n = Eigen::VectorXd::Zero(S.rows());
    const Eigen::Isometry3d T0_inv = a.T[0].inverse();
    for (int c = 1; c < cams; ++c) n.segment<3>(6 * (c - 1) + 3) = (a.T[static_cast<size_t>(c)] * T0_inv).translation();
    if (!(n.norm() > 0.0)) return out;
    n.normalize();
    const double scale_weight = S.trace() / static_cast<double>(S.rows());
    if (!(scale_weight > 0.0)) return out;
    S.noalias() += scale_weight * n * n.transpose();
    const Eigen::LLT<Eigen::MatrixXd> llt(S);
    // Only the scale may be undetermined: a keyframe the points hardly hold leaves S nearly
    // singular still, and a variance from it would be noise; no covariance then.
    if (llt.info() != Eigen::Success || !(llt.rcond() > kMinReciprocalCondition)) return out;
    Eigen::MatrixXd left = llt.solve(Eigen::MatrixXd::Identity(S.rows(), S.cols()));
    left.noalias() -= (1.0 / scale_weight) * n * n.transpose();
    // The track-clustered sandwich S^+ M S^+ (TrackSpread; scaled by 2 N / dof for the residuals'
    // lost degrees of freedom) plus the independent-error model sigma^2 S^+ weighted by
    // alpha below, as a floor: with fewer tracks than pose unknowns M is singular, and until
    // they outnumber them well its estimate is noisy. With independent errors the sum
    // overstates the variance by 1 + alpha at most; with errors that drift along the tracks
    // the model alone understates it (the chessboard routine: 4 times, in the trace).
    if (options_.independent_errors) {
      left *= variance;
    } else {
      const double unknown_poses = static_cast<double>(S.rows());
      const double alpha = unknown_poses / (unknown_poses + static_cast<double>(a.points.size()));
      const double small_sample = 2.0 * static_cast<double>(a.obs.size()) / static_cast<double>(dof);
      const Eigen::MatrixXd U = TrackSpread(a, g, Vinv, left);
      Eigen::MatrixXd sandwich = alpha * variance * left;
      sandwich.selfadjointView<Eigen::Lower>().rankUpdate(U, small_sample);
      left = sandwich.selfadjointView<Eigen::Lower>();
    }
    // L_c left L_d^T block by block (L is block diagonal), the held keyframe's rows zero.
    std::vector<Mat6> L(static_cast<size_t>(cams), Mat6::Zero());
    for (int c = 1; c < cams; ++c) {
      const Eigen::Isometry3d& T = a.T[static_cast<size_t>(c)];
      Mat6& Lc = L[static_cast<size_t>(c)];
      Lc.block<3, 3>(0, 0) = T.linear().transpose();
      Lc.block<3, 3>(3, 0) = -core::Hat(T.translation());
      Lc.block<3, 3>(3, 3).setIdentity();
    }
    Eigen::MatrixXd covariance = Eigen::MatrixXd::Zero(6 * cams, 6 * cams);
    for (int c = 1; c < cams; ++c) {
      for (int d = c; d < cams; ++d) {
        const Mat6 block = L[static_cast<size_t>(c)] * left.block<6, 6>(6 * (c - 1), 6 * (d - 1)) *
                           L[static_cast<size_t>(d)].transpose();
        covariance.block<6, 6>(6 * c, 6 * d) = block;
        if (d != c) covariance.block<6, 6>(6 * d, 6 * c) = block.transpose();
      }
    }
    if (!covariance.allFinite()) return out;
    out.covariance = std::move(covariance);
    out.pixel_sigma = f_ * std::sqrt(variance);
    out.independent_errors = options_.independent_errors;
    return out;
  }

  void StoreCovariance(const Segment& seg) {
    if (!options_.pose_covariance) return;
    PoseCovariance c = Covariance(seg);
    if (c.covariance.size() == 0) return;
    std::vector<PoseCovariance>& all = out_.covariances;
    auto it = std::find_if(all.begin(), all.end(), [&](const PoseCovariance& p) { return p.segment == seg.id; });
    if (it != all.end()) {
      *it = std::move(c);
    } else {
      all.push_back(std::move(c));
    }
  }

  // Keyframe k leaves the covariance that covers it: its rows and columns go (the others'
  // marginal covariance is what remains).
  void ForgetCovariance(int k) {
    std::vector<PoseCovariance>& all = out_.covariances;
    for (PoseCovariance& p : all) {
      const auto it = std::find(p.keyframes.begin(), p.keyframes.end(), k);
      if (it == p.keyframes.end()) continue;
      const int at = static_cast<int>(it - p.keyframes.begin());
      const int n = 6 * static_cast<int>(p.keyframes.size());
      std::vector<int> keep;
      for (int r = 0; r < n; ++r) {
        if (r / 6 != at) keep.push_back(r);
      }
      Eigen::MatrixXd reduced(keep.size(), keep.size());
      for (size_t r = 0; r < keep.size(); ++r) {
        for (size_t c = 0; c < keep.size(); ++c) reduced(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = p.covariance(keep[r], keep[c]);
      }
      p.covariance = std::move(reduced);
      p.keyframes.erase(it);
    }
    all.erase(std::remove_if(all.begin(), all.end(), [](const PoseCovariance& p) { return p.keyframes.empty(); }),
              all.end());
  }

  void Gauge(Segment* seg) {
    const Eigen::Isometry3d T0 = poses_[seg->keyframes[0]];
    const Eigen::Isometry3d T0_inv = T0.inverse();
    const Eigen::Isometry3d T1 = poses_[seg->keyframes[1]] * T0_inv;
    const double baseline = T1.inverse().translation().norm();
    const double s = baseline > 0.0 ? 1.0 / baseline : 1.0;
    for (int kf : seg->keyframes) {
      Eigen::Isometry3d T = poses_[kf] * T0_inv;
      T.translation() *= s;
      poses_[kf] = T;
    }
    for (auto& [id, p] : seg->points) p = s * (T0 * p);
  }

  void Score(int kf, const Segment& seg, KeyframePose* out) const {
    double sum = 0.0;
    int n = 0;
    for (const auto& [id, x] : ObsOf(kf)) {
      const auto it = seg.points.find(id);
      if (it == seg.points.end()) continue;
      const double e = (ProjectNormalised(poses_.at(kf), it->second) - x).norm();
      if (e > InlierNormalised()) continue;
      sum += e * e;
      ++n;
    }
    out->inliers = n;
    out->reprojection_rms_px = n > 0 ? f_ * std::sqrt(sum / n) : 0.0;
  }

  CameraModel camera_;
  ReconstructionOptions options_;
  double f_;
  std::deque<Observations> obs_;  // per kept keyframe, from first_
  int first_ = 0;                 // index of the oldest kept keyframe
  std::map<int, Eigen::Isometry3d> poses_;
  Reconstruction out_;
  Segment seg_;                 // the open segment, when open_
  bool open_ = false;
  std::vector<int> pending_;    // keyframes waiting to start a segment, ascending
  int tried_from_ = -1;         // the pending keyframe whose pairs were tried last
  std::string why_not_;         // why the last pair tried did not start a segment
  std::string reason_;          // why the next segment starts
  int closed_points_ = 0;       // structure points of the closed segments
};

void ReconstructionOptions::Validate() const {
  auto fail = [](const std::string& what) { throw std::invalid_argument("reconstruction: " + what); };
  if (!(inlier_px > 0.0) || !std::isfinite(inlier_px)) fail("inlier_px must be a positive number");
  if (min_init_points < 8) fail("min_init_points must be at least 8");
  if (!(min_init_parallax_deg >= 0.0 && min_init_parallax_deg < 90.0)) fail("min_init_parallax_deg must be in [0, 90)");
  if (!(min_point_parallax_deg >= 0.0 && min_point_parallax_deg < 90.0)) fail("min_point_parallax_deg must be in [0, 90)");
  if (min_pose_inliers < 6) fail("min_pose_inliers must be at least 6");
  if (refinement_rounds < 0 || refinement_rounds > 1000) fail("refinement_rounds must be within 0..1000");
  if (window_keyframes < 0 || window_keyframes == 1) fail("window_keyframes must be 0 (all) or at least 2");
  if (max_keyframes != 0 && (max_keyframes < 4 || max_keyframes < window_keyframes + 2)) {
    fail("max_keyframes must be 0 (all) or at least 4 and window_keyframes + 2");
  }
}

IncrementalReconstruction::IncrementalReconstruction(const CameraModel& camera,
                                                     const ReconstructionOptions& options) {
  options.Validate();
  camera.Validate();
  impl_ = std::make_unique<Impl>(camera, options);
}

IncrementalReconstruction::~IncrementalReconstruction() = default;
IncrementalReconstruction::IncrementalReconstruction(IncrementalReconstruction&&) noexcept = default;
IncrementalReconstruction& IncrementalReconstruction::operator=(IncrementalReconstruction&&) noexcept = default;

int IncrementalReconstruction::Add(const std::vector<Track>& tracks) { return impl_->Add(tracks); }

void IncrementalReconstruction::Finish() { impl_->Finish(); }

void IncrementalReconstruction::UpdateCovariance() { impl_->UpdateCovariance(); }

const Reconstruction& IncrementalReconstruction::result() const { return impl_->out_; }

int IncrementalReconstruction::keyframes() const {
  return impl_->first_ + static_cast<int>(impl_->obs_.size());
}

Reconstruction ReconstructKeyframes(const std::vector<std::vector<Track>>& keyframes,
                                    const CameraModel& camera, const ReconstructionOptions& options) {
  IncrementalReconstruction r(camera, options);
  for (const std::vector<Track>& tracks : keyframes) r.Add(tracks);
  r.Finish();
  return r.result();
}

}  // namespace handeye::vision
