#include "handeye/vision/point_tracker.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <visp3/klt/vpKltOpencv.h>

namespace handeye::vision {
namespace {

// Pyramid levels of the backward pass (see Process).
constexpr int kBackwardLevels = 0;
// The patch check's side, pixels: fixed, whatever the Lucas-Kanade window, so that a small
// window's chance matches (a track that jumped onto an occluding object's texture and came
// back) still differ over the larger patch.
constexpr int kCheckSide = 15;
// Anchor: a patch aligned this few frames ago that cannot be aligned now marks a bad track
// (dropped); after longer, the view may just have changed too much (the patch is retaken).
constexpr int64_t kRecentAlignmentFrames = 15;
// A track's velocity into the last frame when it was found there (Impl::Predict).
constexpr float kUnknownVelocity = std::numeric_limits<float>::quiet_NaN();
// The constant-velocity prediction spans at most this many times the shortest frame interval
// seen (Impl::Predict): three frames dropped in a row, or two held and one dropped. Beyond,
// the stream paused and the motion may have changed: no prediction.
constexpr double kMaxPredictionSpan = 4.0;
// A frame in which at least this share of at least kMinHeldTracks tracks is lost or dropped at
// once is held (Process), at most kMaxHeldFrames in a row.
constexpr double kHoldLostShare = 0.8;
constexpr size_t kMinHeldTracks = 40;
constexpr int kMaxHeldFrames = 2;

// The smaller eigenvalue of the structure tensor (the mean of g g^T, g the central-difference
// gradient) over the kCheckSide x kCheckSide patch of `image` centred on `at`, (grey / px)^2.
double CornerStrength(const cv::Mat& image, const cv::Point2f& at) {
  cv::Mat p;
  cv::getRectSubPix(image, cv::Size(kCheckSide + 2, kCheckSide + 2), at, p, CV_32F);
  double xx = 0.0, xy = 0.0, yy = 0.0;
  for (int y = 1; y <= kCheckSide; ++y) {
    for (int x = 1; x <= kCheckSide; ++x) {
      const double gx = 0.5 * (p.at<float>(y, x + 1) - p.at<float>(y, x - 1));
      const double gy = 0.5 * (p.at<float>(y + 1, x) - p.at<float>(y - 1, x));
      xx += gx * gx;
      xy += gx * gy;
      yy += gy * gy;
    }
  }
  const double n = kCheckSide * kCheckSide;
  xx /= n;
  xy /= n;
  yy /= n;
  return 0.5 * (xx + yy - std::sqrt((xx - yy) * (xx - yy) + 4.0 * xy * xy));
}

// A small deterministic generator for the parallax check's samples: the same frames give the
// same tracks.
class Draws {
 public:
  size_t Below(size_t n) {
    state_ = state_ * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<size_t>(state_ >> 33) % n;
  }

 private:
  uint64_t state_ = 0x9E3779B97F4A7C15ULL;
};

// The parallax check judges a frame only when at least this share of the tracks off the
// plane agree on the epipole.
constexpr double kMinAgreement = 0.8;
// ... and it drops a track only beyond this many robust standard deviations of the tracks'
// distances from their lines (or the threshold, whichever is larger).
constexpr double kNoiseMultiple = 5.0;

// RANSAC's draws for a sample of `size` to be all inliers with probability 0.995 when a share
// w of the data are, at most `most`.
int DrawsNeeded(double w, int size, int most) {
  const double clean = std::pow(w, size);
  if (!(clean < 1.0)) return 0;
  const double draws = std::ceil(std::log(0.005) / std::log1p(-clean));
  return std::isfinite(draws) && draws < static_cast<double>(most) ? static_cast<int>(draws) : most;
}

// The homography through four correspondences (h33 = 1); false when their system is singular.
// A nearly degenerate sample (three points almost on a line) gives a homography that few
// tracks agree with, which the RANSAC then passes over.
bool HomographyOf4(const std::array<Eigen::Vector2d, 4>& x, const std::array<Eigen::Vector2d, 4>& y,
                   Eigen::Matrix3d* H) {
  Eigen::Matrix<double, 8, 8> A;
  Eigen::Matrix<double, 8, 1> b;
  for (int i = 0; i < 4; ++i) {
    const double u = x[i].x(), v = x[i].y(), p = y[i].x(), q = y[i].y();
    A.row(2 * i) << u, v, 1, 0, 0, 0, -u * p, -v * p;
    A.row(2 * i + 1) << 0, 0, 0, u, v, 1, -u * q, -v * q;
    b(2 * i) = p;
    b(2 * i + 1) = q;
  }
  const Eigen::PartialPivLU<Eigen::Matrix<double, 8, 8>> lu(A);
  if (!(std::abs(lu.determinant()) > 1e-18)) return false;
  const Eigen::Matrix<double, 8, 1> h = lu.solve(b);
  *H << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1.0;
  return H->allFinite();
}

// The homography fitted to the correspondences `use` by least squares (the direct linear
// transform on coordinates centred and scaled to unit spread).
Eigen::Matrix3d FitHomography(const std::vector<Eigen::Vector2d>& x, const std::vector<Eigen::Vector2d>& y,
                              const std::vector<size_t>& use) {
  auto normaliser = [&use](const std::vector<Eigen::Vector2d>& p) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (size_t i : use) mean += p[i];
    mean /= static_cast<double>(use.size());
    double spread = 0.0;
    for (size_t i : use) spread += (p[i] - mean).norm();
    spread = std::max(spread / static_cast<double>(use.size()), 1e-12);
    Eigen::Matrix3d T;
    T << 1.0 / spread, 0, -mean.x() / spread, 0, 1.0 / spread, -mean.y() / spread, 0, 0, 1;
    return T;
  };
  const Eigen::Matrix3d Tx = normaliser(x), Ty = normaliser(y);
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (size_t i : use) {
    const Eigen::Vector3d u = Tx * x[i].homogeneous(), v = Ty * y[i].homogeneous();
    Eigen::Matrix<double, 2, 9> a;
    a << 0, 0, 0, -u.transpose(), v.y() * u.transpose(),  //
        u.transpose(), 0, 0, 0, -v.x() * u.transpose();
    AtA += a.transpose() * a;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(AtA);
  const Eigen::Matrix<double, 9, 1> h = eig.eigenvectors().col(0);
  Eigen::Matrix3d Hn;
  Hn << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), h(8);
  return Ty.inverse() * Hn * Tx;
}

// The parallax check (PointTrackerOptions::max_parallax_px). `before` and `after`: each
// track's undistorted normalised coordinates in the previous and the new frame; `threshold`
// in the same units. A rigid scene's point lies where the homography of a plane puts it plus
// a parallax along the line through there from the epipole. Returns, per track, how far its
// step leaves that line; 0 for the tracks the check cannot judge (too few tracks, no plane
// or no epipole that most tracks agree on: then nothing is dropped). *drop_threshold: the
// distance above which a track is to be dropped (at least `threshold`, more when the tracks
// are noisy).
std::vector<double> ParallaxResidual(const std::vector<Eigen::Vector2d>& before,
                                     const std::vector<Eigen::Vector2d>& after, double threshold,
                                     double* drop_threshold) {
  const size_t n = before.size();
  *drop_threshold = threshold;
  std::vector<double> out(n, 0.0);
  if (n < 12) return out;
  Draws draws;
  // The plane: RANSAC over four-point homographies, as many draws as an inlier share w
  // needs to be drawn clean with probability 0.995 (at most kPlaneDraws).
  constexpr int kPlaneDraws = 200;
  // Each draw's homography is scored over every track, in single precision and without
  // branches (the loop vectorises); the best one's inliers are listed once at the end.
  std::vector<float> bx(n), by(n), ax(n), ay(n);
  for (size_t i = 0; i < n; ++i) {
    bx[i] = static_cast<float>(before[i].x());
    by[i] = static_cast<float>(before[i].y());
    ax[i] = static_cast<float>(after[i].x());
    ay[i] = static_cast<float>(after[i].y());
  }
  const float threshold2 = static_cast<float>(threshold * threshold);
  auto agreeing = [&](const Eigen::Matrix3d& H) {
    const Eigen::Matrix3f h = H.cast<float>();
    int count = 0;
    for (size_t i = 0; i < n; ++i) {
      const float qx = h(0, 0) * bx[i] + h(0, 1) * by[i] + h(0, 2);
      const float qy = h(1, 0) * bx[i] + h(1, 1) * by[i] + h(1, 2);
      const float qz = h(2, 0) * bx[i] + h(2, 1) * by[i] + h(2, 2);
      const float dx = ax[i] * qz - qx, dy = ay[i] * qz - qy;
      // |after - q / qz|^2 < t^2, multiplied through by qz^2 (qz > 0: in front)
      count += (qz > 0.0f) & (dx * dx + dy * dy < threshold2 * qz * qz);
    }
    return count;
  };
  Eigen::Matrix3d best_H;
  int best_count = 0;
  int needed = kPlaneDraws;
  for (int draw = 0; draw < needed; ++draw) {
    std::array<size_t, 4> pick{};
    for (size_t& p : pick) p = draws.Below(n);
    if (pick[0] == pick[1] || pick[0] == pick[2] || pick[0] == pick[3] || pick[1] == pick[2] || pick[1] == pick[3] ||
        pick[2] == pick[3]) {
      continue;
    }
    std::array<Eigen::Vector2d, 4> x, y;
    for (int k = 0; k < 4; ++k) {
      x[k] = before[pick[k]];
      y[k] = after[pick[k]];
    }
    Eigen::Matrix3d H;
    if (!HomographyOf4(x, y, &H)) continue;
    const int count = agreeing(H);
    if (count > best_count) {
      best_count = count;
      best_H = H;
      needed = DrawsNeeded(static_cast<double>(count) / static_cast<double>(n), 4, kPlaneDraws);
    }
  }
  if (best_count < 8) return out;
  std::vector<size_t> best_inliers;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d q = best_H * before[i].homogeneous();
    if (q.z() > 0.0 && (after[i] - q.head<2>() / q.z()).squaredNorm() < threshold * threshold) best_inliers.push_back(i);
  }
  if (best_inliers.size() < 8) return out;
  const Eigen::Matrix3d H = FitHomography(before, after, best_inliers);
  if (!H.allFinite()) return out;
  std::vector<Eigen::Vector2d> residual(n), predicted(n);
  std::vector<size_t> off;  // off the plane: their parallax lines fix the epipole
  for (size_t i = 0; i < n; ++i) {
    predicted[i] = (H * before[i].homogeneous()).hnormalized();
    residual[i] = after[i] - predicted[i];
    if (residual[i].norm() > threshold) off.push_back(i);
  }
  if (off.empty()) return out;
  // The component of track i's residual across the line towards the epipole e (homogeneous,
  // possibly at infinity).
  auto across = [&](const Eigen::Vector3d& e, size_t i) {
    Eigen::Vector2d u(e.x() - e.z() * predicted[i].x(), e.y() - e.z() * predicted[i].y());
    if (!(u.norm() > 1e-12)) return residual[i].norm();
    u.normalize();
    return std::abs(residual[i].x() * u.y() - residual[i].y() * u.x());
  };
  auto line = [&](size_t i) { return Eigen::Vector3d(predicted[i].homogeneous().cross(after[i].homogeneous())); };
  Eigen::Vector3d best_e = Eigen::Vector3d::Zero();
  size_t best = 0;
  if (off.size() >= 6) {
    constexpr int kEpipoleDraws = 100;
    int needed_e = kEpipoleDraws;
    for (int it = 0; it < needed_e; ++it) {
      const size_t i = off[draws.Below(off.size())], j = off[draws.Below(off.size())];
      if (i == j) continue;
      Eigen::Vector3d e = line(i).cross(line(j));
      if (!(e.norm() > 1e-15)) continue;
      e.normalize();
      size_t agree = 0;
      for (size_t k : off) agree += across(e, k) < threshold;
      if (agree > best) {
        best = agree;
        best_e = e;
        needed_e = DrawsNeeded(static_cast<double>(best) / static_cast<double>(off.size()), 2, kEpipoleDraws);
      }
    }
  }
  if (best == 0) return out;
  // The epipole refined: the point nearest (in least squares) to the agreeing parallax lines,
  // each scaled to a unit normal.
  Eigen::Matrix3d LtL = Eigen::Matrix3d::Zero();
  for (size_t k : off) {
    if (!(across(best_e, k) < threshold)) continue;
    const Eigen::Vector3d l = line(k);
    const double norm = l.head<2>().norm();
    if (norm > 0.0) LtL += l * l.transpose() / (norm * norm);
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> refined(LtL);
  const Eigen::Vector3d e = refined.eigenvectors().col(0);
  size_t agree = 0;
  for (size_t k : off) agree += across(e, k) < threshold;
  if (agree >= best) {
    best_e = e;
    best = agree;
  }
  // The tracks' own noise, from every track's distance across its line (most are good): the
  // threshold rises to kNoiseMultiple times its robust standard deviation when that is
  // larger, so that noisy tracks (a blurred or dark image) are not dropped for their noise.
  std::vector<double> all(n);
  for (size_t i = 0; i < n; ++i) all[i] = across(best_e, i);
  std::vector<double> sorted = all;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<ptrdiff_t>(n / 2), sorted.end());
  *drop_threshold = std::max(threshold, kNoiseMultiple * 1.4826 * sorted[n / 2]);
  // A frame the plane and epipole do not explain (most tracks off the plane disagree: tracks
  // sliding along straight edges, a scene that is not rigid) is not judged.
  if (static_cast<double>(best) < kMinAgreement * static_cast<double>(off.size())) return out;
  for (size_t i : off) out[i] = all[i];
  return out;
}

cv::Mat Wrap(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
}

// ViSP's tracker, fed pyramids: vpKltOpencv::track builds the pyramids of both images (and the
// derivatives of the older one) on every call, although the newer image's pyramid is the next
// call's older one and the backward check needs it too. Track does what vpKltOpencv::track
// does (ViSP keeps the points, their ids and the lost ones' removal) on pyramids, with their
// derivatives, that PointTracker builds once per frame, in two passes: the levels above the
// full image with a smaller window (they only bring a point within reach of the full image),
// then the full image with ViSP's window from there. Everything else is ViSP's.
//
// With a prediction of where each point is (PointTracker's constant velocity), the coarse
// pass starts there and runs on the first level above the full image only: a prediction off
// by a pixel or two is within its reach, and the levels above cost as much per point as the
// full image does. A point that the predicted pass loses, or finds far from the prediction,
// is tracked again through the whole pyramid from where it was (a dropped frame, a jerk), and
// so is one that PointTracker's checks reject (Retrack).
class PyramidKlt : public vpKltOpencv {
 public:
  // `guess`: per point, where to start on the full image (NaN: no prediction for it), or
  // empty (none).
  void Track(const std::vector<cv::Mat>& previous, const std::vector<cv::Mat>& current, int coarse_window,
             const std::vector<cv::Point2f>& guess) {
    std::swap(m_points[1], m_points[0]);
    retracked_ = 0;
    const size_t n = m_points[0].size();
    m_points[1].resize(n);
    status_.assign(n, 0);
    predicted_.assign(n, 0);
    all_.resize(n);
    for (size_t i = 0; i < n; ++i) all_[i] = i;
    if (guess.size() == n) {
      std::vector<size_t> known;
      for (size_t i = 0; i < n; ++i) {
        if (std::isnan(guess[i].x)) continue;
        known.push_back(i);
        m_points[1][i] = guess[i];
      }
      Pass(previous, current, coarse_window, known, true);
      // A point found farther than kTrustedPx from its prediction is tracked again (the
      // prediction was off: what it found may be a false match that the checks, which start
      // the backward pass where the point was, would let pass), and so is a new one (no
      // prediction); when many of the predicted points are off, the prediction has broken
      // down for the frame (the motion reversed, a frame was dropped) and every point is.
      // New points do not count there: after a detection a third of the points are new, and
      // counting them sent every point of the next frame through the whole pyramid.
      std::vector<size_t> again;
      size_t broken = 0;
      for (size_t i = 0; i < n; ++i) {
        const cv::Point2f d = m_points[1][i] - guess[i];
        predicted_[i] = status_[i] && d.x * d.x + d.y * d.y <= kTrustedPx * kTrustedPx;  // false for NaN
        if (predicted_[i]) continue;
        again.push_back(i);
        broken += !std::isnan(guess[i].x);
      }
      if (static_cast<double>(broken) > kBrokenShare * static_cast<double>(known.size())) {
        again = all_;
        predicted_.assign(n, 0);
      }
      for (size_t i : again) m_points[1][i] = m_points[0][i];
      Pass(previous, current, coarse_window, again, false);
      retracked_ = static_cast<int>(again.size());
    } else {
      Pass(previous, current, coarse_window, all_, false);
    }
    size_t kept = 0;
    for (size_t i = 0; i < n; ++i) {
      if (!status_[i]) continue;
      m_points[0][kept] = m_points[0][i];
      m_points[1][kept] = m_points[1][i];
      m_points_id[kept] = m_points_id[i];
      predicted_[kept] = predicted_[i];
      ++kept;
    }
    m_points[0].resize(kept);
    m_points[1].resize(kept);
    m_points_id.resize(kept);
    predicted_.resize(kept);
  }
  // Tracks the points `which` (indices into features()) again through the whole pyramid from
  // where they were; *found[k] tells whether which[k] was found (its position updated).
  void Retrack(const std::vector<cv::Mat>& previous, const std::vector<cv::Mat>& current, int coarse_window,
               const std::vector<size_t>& which, std::vector<bool>* found) {
    status_.assign(m_points[1].size(), 0);
    Pass(previous, current, coarse_window, which, false);
    found->resize(which.size());
    for (size_t k = 0; k < which.size(); ++k) {
      (*found)[k] = status_[which[k]] != 0;
      predicted_[which[k]] = 0;
    }
  }
  // Per feature: whether the predicted pass found it.
  const std::vector<uchar>& predicted() const { return predicted_; }
  // How many points the last Track tracked again through the whole pyramid.
  int retracked() const { return retracked_; }
  const std::vector<cv::Point2f>& features() const { return m_points[1]; }
  const std::vector<long>& feature_ids() const { return m_points_id; }
  // Replaces the features (positions and ids, as the next Track starts from them).
  void SetFeatures(const std::vector<cv::Point2f>& points, const std::vector<long>& ids) {
    m_points[1] = points;
    m_points_id = ids;
  }

 private:
  // Tracks the points `which` of m_points[0] into m_points[1] and sets their status_: the
  // coarse pass from m_points[1] halved on the first level above the full image (predicted),
  // or from where they were through every level; then the full image.
  void Pass(const std::vector<cv::Mat>& previous, const std::vector<cv::Mat>& current, int coarse_window,
            const std::vector<size_t>& which, bool predicted) {
    if (which.empty()) return;
    const size_t n = which.size();
    from_.resize(n);
    to_.resize(n);
    for (size_t k = 0; k < n; ++k) from_[k] = m_points[0][which[k]];
    pass_status_.assign(n, 1);
    if (m_pyrMaxLevel > 0 && previous.size() > 2 && current.size() > 2) {
      // Levels 1 and up (every other entry: the pyramids carry their derivatives).
      const std::vector<cv::Mat> previous_coarse(previous.begin() + 2, previous.end());
      const std::vector<cv::Mat> current_coarse(current.begin() + 2, current.end());
      half_.resize(n);
      coarse_.resize(n);
      for (size_t k = 0; k < n; ++k) {
        half_[k] = 0.5f * from_[k];
        coarse_[k] = 0.5f * m_points[1][which[k]];
      }
      cv::calcOpticalFlowPyrLK(previous_coarse, current_coarse, half_, coarse_, pass_status_, error_,
                               cv::Size(coarse_window, coarse_window), predicted ? 0 : m_pyrMaxLevel - 1, m_termcrit,
                               predicted ? cv::OPTFLOW_USE_INITIAL_FLOW : 0, m_minEigThreshold);
      for (size_t k = 0; k < n; ++k) to_[k] = 2.0f * coarse_[k];
    } else if (predicted) {
      for (size_t k = 0; k < n; ++k) to_[k] = m_points[1][which[k]];
    } else {
      to_ = from_;
    }
    cv::calcOpticalFlowPyrLK(previous, current, from_, to_, fine_status_, error_, cv::Size(m_winSize, m_winSize), 0,
                             m_termcrit, cv::OPTFLOW_USE_INITIAL_FLOW, m_minEigThreshold);
    for (size_t k = 0; k < n; ++k) {
      status_[which[k]] = pass_status_[k] && fine_status_[k];
      m_points[1][which[k]] = to_[k];
    }
  }

  // See Track.
  static constexpr float kTrustedPx = 2.0f;
  static constexpr double kBrokenShare = 0.25;

  std::vector<uchar> status_, pass_status_, fine_status_, predicted_;
  int retracked_ = 0;
  std::vector<float> error_;
  std::vector<size_t> all_;
  std::vector<cv::Point2f> from_, to_, half_, coarse_;
};

// A track's patch in the image where it was found, and the affine warp that maps it into the
// newest keyframe (Anchor): inverse-compositional Lucas-Kanade with the six affine parameters
// and the patch's brightness and contrast normalised (exposure changes). A translation-only
// window that follows a patch from frame to frame drifts as the view of it changes (a turn,
// a change of scale; on the tracking benchmark 0.4 px median after 20 to 50 frames), and so
// does any chain of such steps; the affine warp from the first view follows the change.
class Patch {
 public:
  static constexpr int kHalf = 7;  // a 15 x 15 patch
  static constexpr int kSide = 2 * kHalf + 1;
  int64_t aligned_frame = 0;  // the tracker's frame count when it was taken or last aligned

  // From `image` (the full image, with its border) around `at`; false when too flat.
  bool Capture(const cv::Mat& image, const Eigen::Vector2d& at) {
    cv::Mat p;
    cv::getRectSubPix(image, cv::Size(kSide + 2, kSide + 2), cv::Point2f(static_cast<float>(at.x()), static_cast<float>(at.y())), p,
                      CV_32F);
    double mean = 0.0;
    for (int y = 0; y < kSide; ++y) {
      for (int x = 0; x < kSide; ++x) mean += p.at<float>(y + 1, x + 1);
    }
    mean /= kSide * kSide;
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    double var = 0.0;
    for (int y = 0; y < kSide; ++y) {
      for (int x = 0; x < kSide; ++x) {
        const int i = y * kSide + x;
        t_[i] = p.at<float>(y + 1, x + 1) - static_cast<float>(mean);
        var += t_[i] * t_[i];
        const double gx = 0.5 * (p.at<float>(y + 1, x + 2) - p.at<float>(y + 1, x));
        const double gy = 0.5 * (p.at<float>(y + 2, x + 1) - p.at<float>(y, x + 1));
        const double u = x - kHalf, v = y - kHalf;
        sd_.row(i) << gx * u, gy * u, gx * v, gy * v, gx, gy;
        H += sd_.row(i).transpose() * sd_.row(i);
      }
    }
    sigma_ = std::sqrt(var / (kSide * kSide));
    A_.setIdentity();
    // The linear part damped (its diagonal a quarter up, as a Levenberg-Marquardt step would):
    // on a patch with little structure the warp's scale and shear are hardly constrained, and
    // an undamped step lets them wander, dragging the centre along (most alignments on the
    // pure-translation scenario did not converge); more damping keeps the warp from following
    // the view (doubled: 0.37 deg off on the chessboard routine's seed 8 instead of 0.09).
    for (int k = 0; k < 4; ++k) H(k, k) *= 1.25;
    Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
    if (ldlt.info() != Eigen::Success || !(sigma_ > 1.0)) return false;
    H_inv_ = ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
    return H_inv_.allFinite();
  }

  enum class Outcome { kAligned, kFailed, kOutside };
  // Aligns the patch with `image` starting at *at (the warp's linear part from the last
  // alignment); when aligned *at is where the patch's centre lies. Failed when it does not
  // converge, the warp degenerates, or the aligned patch's mean absolute difference (on the
  // patch's contrast) exceeds max_error; outside when the warped patch leaves the image.
  Outcome Align(const cv::Mat& image, double max_error, Eigen::Vector2d* at) {
    Eigen::Matrix2d A = A_;
    Eigen::Vector2d d = *at;
    std::array<float, kSide * kSide> w{};
    for (int it = 0; it < kIterations; ++it) {
      if (!Sample(image, A, d, &w)) return Outcome::kOutside;
      double mean = 0.0, var = 0.0;
      for (float v : w) mean += v;
      mean /= kSide * kSide;
      for (float& v : w) {
        v -= static_cast<float>(mean);
        var += v * v;
      }
      const double gain = std::sqrt(var / (kSide * kSide));
      if (!(gain > 0.5)) return Outcome::kFailed;
      const double g = sigma_ / gain;
      Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
      double error = 0.0;
      for (int i = 0; i < kSide * kSide; ++i) {
        const double e = g * w[static_cast<size_t>(i)] - t_[i];
        b += sd_.row(i).transpose() * e;
        error += std::abs(e);
      }
      const Eigen::Matrix<double, 6, 1> dp = H_inv_ * b;
      // W(x) = A x + d composed with the inverse of the increment's warp.
      Eigen::Matrix2d Ad;
      Ad << 1.0 + dp(0), dp(2), dp(1), 1.0 + dp(3);
      const Eigen::Matrix2d Ad_inv = Ad.inverse();
      const Eigen::Vector2d shift = -Ad_inv * dp.tail<2>();
      d += A * shift;
      A = A * Ad_inv;
      const double det = A.determinant();
      if (!A.allFinite() || !(det > 0.25 && det < 4.0)) return Outcome::kFailed;
      if ((A * shift).norm() < kConvergedPx) {
        if (!(error / (kSide * kSide) <= max_error)) return Outcome::kFailed;
        A_ = A;
        *at = d;
        return Outcome::kAligned;
      }
    }
    return Outcome::kFailed;
  }

 private:
  static constexpr int kIterations = 15;
  static constexpr double kConvergedPx = 0.03;

  // The image under the warped patch, bilinear; false when it leaves the image (and border).
  static bool Sample(const cv::Mat& image, const Eigen::Matrix2d& A, const Eigen::Vector2d& d,
                     std::array<float, kSide * kSide>* out) {
    // `image` is a view into a bordered buffer: its own size bounds the samples.
    for (int y = 0; y < kSide; ++y) {
      for (int x = 0; x < kSide; ++x) {
        const Eigen::Vector2d q = A * Eigen::Vector2d(x - kHalf, y - kHalf) + d;
        if (!(q.x() >= 0.0 && q.y() >= 0.0 && q.x() < image.cols - 1 && q.y() < image.rows - 1)) return false;
        const int x0 = static_cast<int>(q.x()), y0 = static_cast<int>(q.y());
        const double fx = q.x() - x0, fy = q.y() - y0;
        const uchar* r0 = image.ptr<uchar>(y0) + x0;
        const uchar* r1 = image.ptr<uchar>(y0 + 1) + x0;
        (*out)[static_cast<size_t>(y * kSide + x)] =
            static_cast<float>((1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]));
      }
    }
    return true;
  }

  std::array<float, kSide * kSide> t_{};  // zero-mean intensities
  Eigen::Matrix<double, kSide * kSide, 6> sd_;  // steepest-descent images
  Eigen::Matrix<double, 6, 6> H_inv_ = Eigen::Matrix<double, 6, 6>::Identity();
  double sigma_ = 0.0;  // the patch's contrast (intensity standard deviation)
  Eigen::Matrix2d A_ = Eigen::Matrix2d::Identity();
};

}  // namespace

void PointTrackerOptions::Validate() const {
  auto fail = [](const std::string& what) { throw std::invalid_argument("point tracker: " + what); };
  if (max_tracks < 8 || max_tracks > 100000) fail("max_tracks must be within 8..100000");
  if (min_tracks < 0 || min_tracks > max_tracks) fail("min_tracks must be within 0..max_tracks");
  if (window_px < 3 || window_px > 101) fail("window_px must be within 3..101");
  if (coarse_window_px < 3 || coarse_window_px > window_px) fail("coarse_window_px must be within 3..window_px");
  if (pyramid_levels < 0 || pyramid_levels > 8) fail("pyramid_levels must be within 0..8");
  if (!(quality > 0.0 && quality < 1.0)) fail("quality must be in (0, 1)");
  if (!(min_distance_px >= 1.0 && min_distance_px <= 1000.0)) fail("min_distance_px must be within 1..1000");
  if (!(min_corner_strength >= 0.0 && min_corner_strength <= 1e6)) fail("min_corner_strength must be within 0..1e6");
  if (!(max_forward_backward_px > 0.0) || !std::isfinite(max_forward_backward_px)) {
    fail("max_forward_backward_px must be a positive number");
  }
  if (!(max_patch_error > 0.0) || !std::isfinite(max_patch_error)) fail("max_patch_error must be a positive number");
  if (!(max_anchor_shift_px > 0.0) || !std::isfinite(max_anchor_shift_px)) {
    fail("max_anchor_shift_px must be a positive number");
  }
  if (border_px < 0 || border_px > 1000) fail("border_px must be within 0..1000");
  if (!(max_parallax_px >= 0.0) || !std::isfinite(max_parallax_px)) fail("max_parallax_px must be a number >= 0");
  if (camera) {
    try {
      camera->Validate();
    } catch (const std::invalid_argument& e) {
      fail(std::string("camera: ") + e.what());
    }
  }
}

struct PointTracker::Impl {
  PointTrackerOptions options;
  PyramidKlt klt;
  bool started = false;
  int64_t next_id = 0;
  int64_t frames_seen = 0;  // images processed
  // The pyramids (with derivatives) of the last image and of the new one; swapped each frame.
  std::vector<cv::Mat> previous, current;
  cv::Size size;
  std::vector<cv::Point2f> previous_points;  // the tracks in `previous`, by id below
  std::vector<Eigen::Vector2d> previous_normalised;  // ... undistorted, normalised (with a camera)
  std::vector<int64_t> previous_ids;
  // Each track's velocity into `previous`, pixels per second (NaN for a track found there), by
  // id as above.
  std::vector<cv::Point2f> previous_velocity;
  int64_t shortest_span_us = 0;  // between two frames kept, since the start; 0: none yet
  int64_t previous_utime = 0;    // the stamp of `previous` (the last frame kept)
  int64_t frame_utime = 0;       // the stamp of the frame being processed, or of the last one
  std::vector<Track> tracks;
  TrackerFrameStats stats;
  int held = 0;  // frames held in a row (Process): their tracks are `none`
  const std::vector<Track> none;
  // Scratch, kept between frames.
  std::vector<cv::Point2f> forward, backward, fresh;
  std::vector<uchar> status;
  std::vector<float> error;
  cv::Mat check_before;
  // The patch check's patches where the tracks arrived in `previous` (a row of kCheckSide^2
  // floats each) and in the new frame; per track in `previous`, its row (-1: none, as after
  // Anchor moved it), so that the next frame's check need not sample it again.
  cv::Mat previous_check, current_check;
  std::vector<int> previous_check_row;
  // Each track's patch where it was found, for Anchor; by id.
  std::unordered_map<int64_t, Patch> patches;

  // New features away from the current tracks and strong enough (min_corner_strength, on the
  // full image), up to max_tracks; their ids are fresh. They are
  // found on the pyramid's first level above the full image when there is one (a quarter of
  // the pixels: the full image's good-features search is most of a detecting frame's cost,
  // and a track starts at any textured point, not only at a corner's sub-pixel peak), their
  // positions doubled.
  void Detect(const cv::Mat& frame) {
    const int room = options.max_tracks - static_cast<int>(tracks.size());
    if (room <= 0) return;
    const bool half = current.size() > 2;
    const cv::Mat& image = half ? current[2] : frame;
    const double scale = half ? 0.5 : 1.0;
    cv::Mat mask(image.size(), CV_8UC1, cv::Scalar(255));
    const int radius = static_cast<int>(std::ceil(scale * options.min_distance_px));
    for (const Track& t : tracks) {
      cv::circle(mask, cv::Point(static_cast<int>(std::lround(scale * t.pixel.x())), static_cast<int>(std::lround(scale * t.pixel.y()))),
                 radius, cv::Scalar(0), cv::FILLED);
    }
    const int b = static_cast<int>(std::ceil(scale * options.border_px));
    if (b > 0) {
      mask.rowRange(0, std::min(b, mask.rows)).setTo(0);
      mask.rowRange(std::max(0, mask.rows - b), mask.rows).setTo(0);
      mask.colRange(0, std::min(b, mask.cols)).setTo(0);
      mask.colRange(std::max(0, mask.cols - b), mask.cols).setTo(0);
    }
    fresh.clear();
    cv::goodFeaturesToTrack(image, fresh, room, options.quality, scale * options.min_distance_px, mask, 3, false);
    for (cv::Point2f& p : fresh) p *= static_cast<float>(1.0 / scale);
    int added = 0;
    for (const cv::Point2f& p : fresh) {
      if (!(CornerStrength(current[0], p) >= options.min_corner_strength)) continue;
      ++added;
      const int64_t id = next_id++;
      klt.addFeature(static_cast<long>(id), p.x, p.y);
      tracks.push_back({id, Eigen::Vector2d(p.x, p.y)});
      Patch patch;
      patch.aligned_frame = frames_seen;
      if (patch.Capture(current[0], tracks.back().pixel)) patches.emplace(id, std::move(patch));
    }
    stats.detected = added;
  }

  // `check_rows`: for the first tracks, their rows of current_check (empty: none).
  void Remember(const std::vector<int>& check_rows = {}) {
    std::swap(previous, current);
    std::swap(previous_check, current_check);
    previous_check_row = check_rows;
    previous_check_row.resize(tracks.size(), -1);
    for (auto it = patches.begin(); it != patches.end();) {
      const bool alive = std::binary_search(tracks.begin(), tracks.end(), Track{it->first, {}},
                                            [](const Track& a, const Track& b) { return a.id < b.id; });
      it = alive ? std::next(it) : patches.erase(it);
    }
    previous_velocity.clear();
    const int64_t span_us = frame_utime - previous_utime;  // 0 on the first frame
    if (span_us > 0 && (shortest_span_us == 0 || span_us < shortest_span_us)) shortest_span_us = span_us;
    const auto per_second = static_cast<float>(1e6 / static_cast<double>(std::max<int64_t>(1, span_us)));
    for (const Track& t : tracks) {
      const ptrdiff_t i = PreviousIndex(t.id);
      const cv::Point2f at(static_cast<float>(t.pixel.x()), static_cast<float>(t.pixel.y()));
      previous_velocity.push_back(i >= 0 ? (at - previous_points[static_cast<size_t>(i)]) * per_second
                                         : cv::Point2f(kUnknownVelocity, kUnknownVelocity));
    }
    previous_utime = frame_utime;
    previous_points.clear();
    previous_ids.clear();
    for (const Track& t : tracks) {
      previous_points.emplace_back(static_cast<float>(t.pixel.x()), static_cast<float>(t.pixel.y()));
      previous_ids.push_back(t.id);
    }
    Normalise();
  }

  // Where each of ViSP's features is expected in the frame being processed: a constant
  // velocity, its own into the last frame kept, over the time between the stamps (a dropped
  // or held frame in between counts); NaN for a track found there (its velocity is not known,
  // and the others' would not do: they differ with depth), which is tracked through the whole
  // pyramid. Empty when no track has a velocity, or when the time since the last frame kept is
  // more than kMaxPredictionSpan times the shortest frame interval seen.
  std::vector<cv::Point2f> Predict() const {
    const std::vector<cv::Point2f>& at = klt.features();
    const std::vector<long>& ids = klt.feature_ids();
    const int64_t span_us = frame_utime - previous_utime;
    if (shortest_span_us == 0 || static_cast<double>(span_us) > kMaxPredictionSpan * static_cast<double>(shortest_span_us)) {
      return {};
    }
    const auto seconds = static_cast<float>(1e-6 * static_cast<double>(span_us));
    std::vector<cv::Point2f> guess(at.size());
    bool any = false;
    for (size_t k = 0; k < at.size(); ++k) {
      const ptrdiff_t i = PreviousIndex(ids[k]);
      const cv::Point2f velocity =
          i >= 0 ? previous_velocity[static_cast<size_t>(i)] : cv::Point2f(kUnknownVelocity, kUnknownVelocity);
      guess[k] = at[k] + velocity * seconds;
      any = any || !std::isnan(velocity.x);
    }
    if (!any) guess.clear();
    return guess;
  }

  // The index of track `id` in previous_ids, or -1.
  ptrdiff_t PreviousIndex(int64_t id) const {
    const auto it = std::lower_bound(previous_ids.begin(), previous_ids.end(), id);
    return it != previous_ids.end() && *it == id ? it - previous_ids.begin() : -1;
  }

  bool ParallaxCheck() const { return options.camera && options.max_parallax_px > 0.0; }

  // previous_normalised from previous_points, for the parallax check.
  void Normalise() {
    previous_normalised.clear();
    if (!ParallaxCheck()) return;
    for (const cv::Point2f& p : previous_points) {
      const Eigen::Vector3d ray = Unproject(*options.camera, Eigen::Vector2d(p.x, p.y));
      previous_normalised.push_back(ray.head<2>());
    }
  }
};

PointTracker::PointTracker(const PointTrackerOptions& options) : impl_(std::make_unique<Impl>()) {
  options.Validate();
  impl_->options = options;
  impl_->klt.setMaxFeatures(options.max_tracks);
  impl_->klt.setWindowSize(options.window_px);
  impl_->klt.setPyramidLevels(options.pyramid_levels);
  impl_->klt.setQuality(options.quality);
  impl_->klt.setMinDistance(options.min_distance_px);
  impl_->klt.setBlockSize(3);
  impl_->klt.setUseHarris(0);
}

PointTracker::~PointTracker() = default;

void PointTracker::Reset() {
  impl_->started = false;
  impl_->held = 0;
  impl_->tracks.clear();
  impl_->patches.clear();
  impl_->previous_velocity.clear();
}

const std::vector<Track>& PointTracker::Anchor() {
  Impl& m = *impl_;
  if (m.held > 0) return m.none;
  if (!m.started) return m.tracks;
  // After Process the frame's pyramid is `previous`: its full image, with the border.
  const cv::Mat& image = m.previous[0];
  int dropped = 0;
  size_t kept = 0;
  for (size_t k = 0; k < m.tracks.size(); ++k) {
    Track& t = m.tracks[k];
    const auto it = m.patches.find(t.id);
    if (it != m.patches.end()) {
      Eigen::Vector2d at = t.pixel;
      const bool recent = m.frames_seen - it->second.aligned_frame <= kRecentAlignmentFrames;
      const Patch::Outcome outcome = it->second.Align(image, m.options.max_patch_error, &at);
      if (outcome == Patch::Outcome::kOutside) {
        // Near the border the warped patch leaves the image: the chain's position stands.
      } else if (outcome == Patch::Outcome::kFailed) {
        if (recent) {  // aligned a few frames ago and lost now: an occlusion, a slide
          m.patches.erase(it);
          ++dropped;
          continue;
        }
        // The view has changed too much since the patch was last aligned (a long move
        // between keyframes): the track goes on from the chain, its patch taken afresh here.
        if (!it->second.Capture(image, t.pixel)) {
          m.patches.erase(it);
        } else {
          it->second.aligned_frame = m.frames_seen;
        }
        ++m.stats.anchor_retaken;
      } else if (!((at - t.pixel).norm() <= m.options.max_anchor_shift_px)) {
        m.patches.erase(it);
        ++dropped;
        continue;
      } else {
        t.pixel = at;
        it->second.aligned_frame = m.frames_seen;
        m.previous_check_row[k] = -1;  // its patch check's patch is no longer where it is
      }
    }
    m.previous_velocity[kept] = m.previous_velocity[k];
    m.previous_check_row[kept] = m.previous_check_row[k];
    m.tracks[kept++] = t;
  }
  m.tracks.resize(kept);
  m.previous_velocity.resize(kept);
  m.previous_check_row.resize(kept);
  std::vector<cv::Point2f> points;
  std::vector<long> ids;
  for (const Track& t : m.tracks) {
    points.emplace_back(static_cast<float>(t.pixel.x()), static_cast<float>(t.pixel.y()));
    ids.push_back(static_cast<long>(t.id));
  }
  m.klt.SetFeatures(points, ids);
  m.previous_points = points;
  m.previous_ids.assign(ids.begin(), ids.end());
  m.Normalise();
  m.stats.anchor_dropped = dropped;
  return m.tracks;
}

const std::vector<Track>& PointTracker::tracks() const { return impl_->held > 0 ? impl_->none : impl_->tracks; }
const TrackerFrameStats& PointTracker::last_frame() const { return impl_->stats; }

const std::vector<Track>& PointTracker::Process(const GrayImage& image, int64_t utime) {
  Impl& m = *impl_;
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * static_cast<size_t>(image.height)) {
    throw std::invalid_argument("PointTracker::Process: image " + std::to_string(image.width) + "x" +
                                std::to_string(image.height) + " with " +
                                std::to_string(image.pixels.size()) + " pixels");
  }
  if (m.started && utime <= m.frame_utime) {
    throw std::invalid_argument("PointTracker::Process: image stamp " + std::to_string(utime) +
                                " us is not after the last image's, " + std::to_string(m.frame_utime) + " us");
  }
  m.stats = TrackerFrameStats{};
  ++m.frames_seen;
  m.frame_utime = utime;
  const cv::Mat frame = Wrap(image);
  if (m.started && frame.size() != m.size) Reset();
  const int w = m.options.window_px;
  cv::buildOpticalFlowPyramid(frame, m.current, cv::Size(w, w), m.options.pyramid_levels, true);
  if (!m.started) {
    // An empty start: ViSP's tracker then holds exactly the features Detect adds.
    m.klt.initTracking(frame, std::vector<cv::Point2f>{}, std::vector<long>{});
    m.tracks.clear();
    m.started = true;
    m.size = frame.size();
    m.previous_utime = utime;  // no frame before this one: no step, no interval
    m.shortest_span_us = 0;
    m.Detect(frame);
    m.Remember();
    return m.tracks;
  }
  if (m.klt.getNbFeatures() > 0) {
    m.klt.Track(m.previous, m.current, m.options.coarse_window_px, m.Predict());
    m.stats.retracked = m.klt.retracked();
  }
  std::vector<cv::Point2f> points = m.klt.features();
  const std::vector<long> ids = m.klt.feature_ids();
  m.stats.lost = static_cast<int>(m.previous_ids.size()) - static_cast<int>(points.size());
  // Where each survivor was in the previous frame (ids ascend there: they were added in order).
  std::vector<cv::Point2f> before;
  std::vector<size_t> before_index;  // into previous_points
  before.reserve(points.size());
  before_index.reserve(points.size());
  for (size_t k = 0; k < points.size(); ++k) {
    const auto it = std::lower_bound(m.previous_ids.begin(), m.previous_ids.end(), static_cast<int64_t>(ids[k]));
    before_index.push_back(static_cast<size_t>(it - m.previous_ids.begin()));
    before.push_back(m.previous_points[before_index.back()]);
  }
  // Why each track is dropped, or kKept.
  enum Verdict : uint8_t { kKept, kBorder, kForwardBackward };
  std::vector<Verdict> verdict(points.size(), kKept);
  const double b = m.options.border_px;
  // The border, forward-backward and patch checks of the tracks `which`.
  auto check = [&](const std::vector<size_t>& which) {
    m.forward.clear();
    m.backward.clear();
    for (size_t k : which) {
      m.forward.push_back(points[k]);
      m.backward.push_back(before[k]);  // the starting guess of the backward pass
    }
    if (which.empty()) return;
    // Started where each point was, the backward pass only has to confirm it: a good track
    // comes back within a fraction of a pixel, which the full image alone resolves, so no
    // pyramid is built for it (a track that would need the pyramid to come back fails).
    cv::calcOpticalFlowPyrLK(m.current, m.previous, m.forward, m.backward, m.status, m.error, cv::Size(w, w),
                             kBackwardLevels,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.01),
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    for (size_t i = 0; i < which.size(); ++i) {
      const size_t k = which[i];
      const cv::Point2f& p = points[k];
      verdict[k] = kKept;
      if (p.x < b || p.y < b || p.x > frame.cols - 1 - b || p.y > frame.rows - 1 - b) {
        verdict[k] = kBorder;
        continue;
      }
      const double dx = m.backward[i].x - before[k].x, dy = m.backward[i].y - before[k].y;
      if (!m.status[i] || std::sqrt(dx * dx + dy * dy) > m.options.max_forward_backward_px) {
        verdict[k] = kForwardBackward;
        continue;
      }
      // The patch check: the mean absolute grey difference between the patch the track left
      // and the one it arrived at.
      const int row = m.previous_check_row[before_index[k]];
      cv::Mat left;
      if (row >= 0) {
        left = m.previous_check.row(row).reshape(1, kCheckSide);
      } else {
        cv::getRectSubPix(m.previous[0], cv::Size(kCheckSide, kCheckSide), before[k], m.check_before, CV_32F);
        left = m.check_before;
      }
      cv::Mat arrived = m.current_check.row(static_cast<int>(k)).reshape(1, kCheckSide);
      cv::getRectSubPix(m.current[0], cv::Size(kCheckSide, kCheckSide), p, arrived, CV_32F);
      if (!(cv::norm(left, arrived, cv::NORM_L1) / (kCheckSide * kCheckSide) <=
            m.options.max_patch_error)) {
        verdict[k] = kForwardBackward;
      }
    }
  };
  m.current_check.create(std::max<int>(1, static_cast<int>(points.size())), kCheckSide * kCheckSide, CV_32F);
  std::vector<size_t> which(points.size());
  for (size_t k = 0; k < points.size(); ++k) which[k] = k;
  check(which);
  // A predicted track the checks reject is tracked again through the whole pyramid (the
  // prediction may have led it astray) and checked again.
  which.clear();
  for (size_t k = 0; k < points.size(); ++k) {
    if (verdict[k] != kKept && m.klt.predicted()[k]) which.push_back(k);
  }
  m.stats.retracked += static_cast<int>(which.size());
  if (!which.empty()) {
    std::vector<bool> found;
    m.klt.Retrack(m.previous, m.current, m.options.coarse_window_px, which, &found);
    std::vector<size_t> found_which;
    for (size_t i = 0; i < which.size(); ++i) {
      if (found[i]) {
        points[which[i]] = m.klt.features()[which[i]];
        found_which.push_back(which[i]);
      }
    }
    check(found_which);
  }
  m.stats.predicted = static_cast<int>(std::count(m.klt.predicted().begin(), m.klt.predicted().end(), 1));
  m.tracks.clear();
  std::vector<bool> keep(points.size(), true);
  for (size_t k = 0; k < points.size(); ++k) {
    keep[k] = verdict[k] == kKept;
    m.stats.border += verdict[k] == kBorder;
    m.stats.forward_backward += verdict[k] == kForwardBackward;
  }
  if (m.ParallaxCheck()) {
    std::vector<Eigen::Vector2d> from, to;
    which.clear();
    for (size_t k = 0; k < points.size(); ++k) {
      if (!keep[k]) continue;
      const Eigen::Vector3d ray = Unproject(*m.options.camera, Eigen::Vector2d(points[k].x, points[k].y));
      from.push_back(m.previous_normalised[before_index[k]]);
      to.push_back(ray.head<2>());
      which.push_back(k);
    }
    // Normalised units: a pixel is about 1 / f there (the distortion changes it by a few
    // per cent towards the corners).
    const double threshold = m.options.max_parallax_px / m.options.camera->fx;
    double drop_threshold = threshold;
    const std::vector<double> across = ParallaxResidual(from, to, threshold, &drop_threshold);
    for (size_t i = 0; i < which.size(); ++i) {
      if (across[i] > drop_threshold) {
        keep[which[i]] = false;
        ++m.stats.parallax;
      }
    }
  }
  // A frame that loses most of the tracks at once (a corrupt frame that still decoded, a
  // flash) is held: nothing of it is kept, it gives no tracks, and the next frame is tracked
  // from the last one that was kept, as after a dropped frame. At most kMaxHeldFrames in a
  // row: a view that stays changed (an occluder, an exposure step, the scene gone) loses its
  // tracks then, as it would without the hold, two frames later.
  const size_t carried = m.previous_ids.size();
  const auto kept_now = static_cast<size_t>(std::count(keep.begin(), keep.end(), true));
  if (carried >= kMinHeldTracks && m.held < kMaxHeldFrames &&
      static_cast<double>(kept_now) <= (1.0 - kHoldLostShare) * static_cast<double>(carried)) {
    ++m.held;
    m.stats.held = true;
    m.klt.SetFeatures(m.previous_points, std::vector<long>(m.previous_ids.begin(), m.previous_ids.end()));
    return m.none;
  }
  m.held = 0;
  // Drop the failures from ViSP's tracker (from the back, so that indices stay valid).
  for (size_t k = points.size(); k-- > 0;) {
    if (!keep[k]) m.klt.suppressFeature(static_cast<int>(k));
  }
  std::vector<int> check_rows;  // each survivor's patch in current_check
  for (size_t k = 0; k < points.size(); ++k) {
    if (!keep[k]) continue;
    m.tracks.push_back({static_cast<int64_t>(ids[k]), Eigen::Vector2d(points[k].x, points[k].y)});
    check_rows.push_back(static_cast<int>(k));
  }
  m.stats.tracked = static_cast<int>(m.tracks.size());
  if (static_cast<int>(m.tracks.size()) < m.options.min_tracks) m.Detect(frame);
  // Ids ascend in m.tracks, as Remember needs: survivors in ViSP's order (which keeps the
  // order the features were added in), then fresh ones.
  auto by_id = [](const Track& a, const Track& c) { return a.id < c.id; };
  if (!std::is_sorted(m.tracks.begin(), m.tracks.end(), by_id)) {
    std::sort(m.tracks.begin(), m.tracks.end(), by_id);
    check_rows.clear();
  }
  m.Remember(check_rows);
  return m.tracks;
}

}  // namespace handeye::vision
