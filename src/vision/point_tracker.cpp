#include "handeye/vision/point_tracker.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <visp3/klt/vpKltOpencv.h>

namespace handeye::vision {
namespace {

// Pyramid levels of the backward pass (see Process).
constexpr int kBackwardLevels = 0;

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
class PyramidKlt : public vpKltOpencv {
 public:
  void Track(const std::vector<cv::Mat>& previous, const std::vector<cv::Mat>& current, int coarse_window) {
    std::swap(m_points[1], m_points[0]);
    const std::vector<cv::Point2f>& from = m_points[0];
    std::vector<cv::Point2f>& to = m_points[1];
    status_.assign(from.size(), 1);
    if (m_pyrMaxLevel > 0 && previous.size() > 2 && current.size() > 2) {
      // Levels 1 and up (every other entry: the pyramids carry their derivatives).
      const std::vector<cv::Mat> previous_coarse(previous.begin() + 2, previous.end());
      const std::vector<cv::Mat> current_coarse(current.begin() + 2, current.end());
      half_.resize(from.size());
      for (size_t i = 0; i < from.size(); ++i) half_[i] = 0.5f * from[i];
      cv::calcOpticalFlowPyrLK(previous_coarse, current_coarse, half_, coarse_, status_, error_,
                               cv::Size(coarse_window, coarse_window), m_pyrMaxLevel - 1, m_termcrit, 0,
                               m_minEigThreshold);
      to.resize(from.size());
      for (size_t i = 0; i < from.size(); ++i) to[i] = 2.0f * coarse_[i];
    } else {
      to = from;
    }
    cv::calcOpticalFlowPyrLK(previous, current, from, to, fine_status_, error_, cv::Size(m_winSize, m_winSize), 0,
                             m_termcrit, cv::OPTFLOW_USE_INITIAL_FLOW, m_minEigThreshold);
    for (size_t i = 0; i < status_.size(); ++i) status_[i] = status_[i] && fine_status_[i];
    size_t kept = 0;
    for (size_t i = 0; i < status_.size(); ++i) {
      if (!status_[i]) continue;
      m_points[0][kept] = m_points[0][i];
      m_points[1][kept] = m_points[1][i];
      m_points_id[kept] = m_points_id[i];
      ++kept;
    }
    m_points[0].resize(kept);
    m_points[1].resize(kept);
    m_points_id.resize(kept);
  }
  const std::vector<cv::Point2f>& features() const { return m_points[1]; }
  const std::vector<long>& feature_ids() const { return m_points_id; }

 private:
  std::vector<uchar> status_, fine_status_;
  std::vector<float> error_;
  std::vector<cv::Point2f> half_, coarse_;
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
  if (!(max_forward_backward_px > 0.0) || !std::isfinite(max_forward_backward_px)) {
    fail("max_forward_backward_px must be a positive number");
  }
  if (!(max_patch_error > 0.0) || !std::isfinite(max_patch_error)) fail("max_patch_error must be a positive number");
  if (border_px < 0 || border_px > 1000) fail("border_px must be within 0..1000");
}

struct PointTracker::Impl {
  PointTrackerOptions options;
  PyramidKlt klt;
  bool started = false;
  int64_t next_id = 0;
  // The pyramids (with derivatives) of the last image and of the new one; swapped each frame.
  std::vector<cv::Mat> previous, current;
  cv::Size size;
  std::vector<cv::Point2f> previous_points;  // the tracks in `previous`, by id below
  std::vector<int64_t> previous_ids;
  std::vector<Track> tracks;
  TrackerFrameStats stats;
  // Scratch, kept between frames.
  std::vector<cv::Point2f> forward, backward, fresh;
  std::vector<uchar> status;
  std::vector<float> error;

  // New features away from the current tracks, up to max_tracks; their ids are fresh. They are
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
    for (const cv::Point2f& p : fresh) {
      const int64_t id = next_id++;
      klt.addFeature(static_cast<long>(id), p.x, p.y);
      tracks.push_back({id, Eigen::Vector2d(p.x, p.y)});
    }
    stats.detected = static_cast<int>(fresh.size());
  }

  void Remember() {
    std::swap(previous, current);
    previous_points.clear();
    previous_ids.clear();
    for (const Track& t : tracks) {
      previous_points.emplace_back(static_cast<float>(t.pixel.x()), static_cast<float>(t.pixel.y()));
      previous_ids.push_back(t.id);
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
  impl_->tracks.clear();
}

const std::vector<Track>& PointTracker::tracks() const { return impl_->tracks; }
const TrackerFrameStats& PointTracker::last_frame() const { return impl_->stats; }

const std::vector<Track>& PointTracker::Process(const GrayImage& image) {
  Impl& m = *impl_;
  m.stats = TrackerFrameStats{};
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * static_cast<size_t>(image.height)) {
    throw std::invalid_argument("PointTracker::Process: image " + std::to_string(image.width) + "x" +
                                std::to_string(image.height) + " with " +
                                std::to_string(image.pixels.size()) + " pixels");
  }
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
    m.Detect(frame);
    m.Remember();
    return m.tracks;
  }
  if (m.klt.getNbFeatures() > 0) m.klt.Track(m.previous, m.current, m.options.coarse_window_px);
  const std::vector<cv::Point2f> points = m.klt.features();
  const std::vector<long> ids = m.klt.feature_ids();
  m.stats.lost = static_cast<int>(m.previous_ids.size()) - static_cast<int>(points.size());
  // Where each survivor was in the previous frame (ids ascend there: they were added in order).
  m.forward.clear();
  std::vector<cv::Point2f> before;
  before.reserve(points.size());
  for (size_t k = 0; k < points.size(); ++k) {
    const auto it = std::lower_bound(m.previous_ids.begin(), m.previous_ids.end(), static_cast<int64_t>(ids[k]));
    before.push_back(m.previous_points[static_cast<size_t>(it - m.previous_ids.begin())]);
    m.forward.push_back(points[k]);
  }
  m.backward = before;  // the starting guess of the backward pass
  if (!m.forward.empty()) {
    // Started where each point was, the backward pass only has to confirm it: a good track
    // comes back within a fraction of a pixel, which the full image alone resolves, so no
    // pyramid is built for it (a track that would need the pyramid to come back fails).
    cv::calcOpticalFlowPyrLK(m.current, m.previous, m.forward, m.backward, m.status, m.error, cv::Size(w, w),
                             kBackwardLevels,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.01),
                             cv::OPTFLOW_USE_INITIAL_FLOW);
  }
  // Drop the failures from ViSP's tracker (from the back, so that indices stay valid).
  m.tracks.clear();
  std::vector<bool> keep(points.size(), true);
  const double b = m.options.border_px;
  for (size_t k = 0; k < points.size(); ++k) {
    const cv::Point2f& p = points[k];
    if (p.x < b || p.y < b || p.x > frame.cols - 1 - b || p.y > frame.rows - 1 - b) {
      keep[k] = false;
      ++m.stats.border;
      continue;
    }
    const double dx = m.backward[k].x - before[k].x, dy = m.backward[k].y - before[k].y;
    if (!m.status[k] || std::sqrt(dx * dx + dy * dy) > m.options.max_forward_backward_px ||
        !(m.error[k] <= m.options.max_patch_error)) {
      keep[k] = false;
      ++m.stats.forward_backward;
    }
  }
  for (size_t k = points.size(); k-- > 0;) {
    if (!keep[k]) m.klt.suppressFeature(static_cast<int>(k));
  }
  for (size_t k = 0; k < points.size(); ++k) {
    if (keep[k]) m.tracks.push_back({static_cast<int64_t>(ids[k]), Eigen::Vector2d(points[k].x, points[k].y)});
  }
  m.stats.tracked = static_cast<int>(m.tracks.size());
  if (static_cast<int>(m.tracks.size()) < m.options.min_tracks) m.Detect(frame);
  // Ids ascend in m.tracks (survivors in ViSP's order, then fresh ones), as Remember needs.
  std::sort(m.tracks.begin(), m.tracks.end(), [](const Track& a, const Track& c) { return a.id < c.id; });
  m.Remember();
  return m.tracks;
}

}  // namespace handeye::vision
