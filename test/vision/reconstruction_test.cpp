#include "handeye/vision/reconstruction.h"

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>
#include <catch2/catch.hpp>

#include "handeye/core/lie.h"

namespace handeye::vision {
namespace {

CameraModel Camera() {
  CameraModel c;
  c.fx = c.fy = 610.0;
  c.cx = 321.3;
  c.cy = 238.7;
  c.distortion << -0.08, 0.05, 0.0004, -0.0003, 0.0;
  return c;
}

struct World {
  std::vector<Eigen::Vector3d> points;            // world frame
  std::vector<Eigen::Isometry3d> T_cam_world;    // per keyframe
};

// Points in a box 0.6 m in front of the first camera, cameras moving about it.
World MakeWorld(int keyframes, int points, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  World w;
  for (int i = 0; i < points; ++i) w.points.emplace_back(0.3 * u(rng), 0.22 * u(rng), 0.6 + 0.15 * u(rng));
  for (int k = 0; k < keyframes; ++k) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    const Eigen::Vector3d centre(0.04 * k * std::cos(k) , 0.03 * k * std::sin(1.3 * k), 0.02 * u(rng));
    T.linear() = core::ExpSO3(Eigen::Vector3d(0.05 * u(rng), 0.08 * u(rng), 0.1 * u(rng)));
    T.translation() = -T.linear() * centre;
    w.T_cam_world.push_back(T);
  }
  return w;
}

std::vector<std::vector<Track>> Observe(const World& w, const CameraModel& camera, double noise_px,
                                        uint32_t seed, const std::vector<int>& first_point = {},
                                        const std::vector<int>& last_point = {}) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<std::vector<Track>> kfs;
  for (size_t k = 0; k < w.T_cam_world.size(); ++k) {
    std::vector<Track> tracks;
    const int from = first_point.empty() ? 0 : first_point[k];
    const int to = last_point.empty() ? static_cast<int>(w.points.size()) : last_point[k];
    for (int i = from; i < to; ++i) {
      const Eigen::Vector3d c = w.T_cam_world[k] * w.points[static_cast<size_t>(i)];
      if (c.z() <= 0.1) continue;
      const Eigen::Vector2d px = Project(camera, c) + noise_px * Eigen::Vector2d(n(rng), n(rng));
      if (px.x() < 0 || px.y() < 0 || px.x() > camera.width - 1 || px.y() > camera.height - 1) continue;
      tracks.push_back({i, px});
    }
    kfs.push_back(tracks);
  }
  return kfs;
}

// The recovered camera motions k -> 0 against the true ones: rotation angle (rad) and
// translation error relative to the true first baseline, the scale taken from that baseline.
void MotionErrors(const World& w, const Reconstruction& r, double* rot, double* trans) {
  *rot = *trans = 0.0;
  const double true_baseline =
      (w.T_cam_world[1] * w.T_cam_world[0].inverse()).inverse().translation().norm();
  for (size_t k = 1; k < w.T_cam_world.size(); ++k) {
    const Eigen::Isometry3d truth = w.T_cam_world[k] * w.T_cam_world[0].inverse();
    Eigen::Isometry3d got = r.keyframes[k].T_cam_world * r.keyframes[0].T_cam_world.inverse();
    got.translation() *= true_baseline;
    *rot = std::max(*rot, core::RotationAngle(truth.linear().transpose() * got.linear()));
    *trans = std::max(*trans, (truth.translation() - got.translation()).norm() / true_baseline);
  }
}

TEST_CASE("exact tracks give the camera motions exactly, one segment at one scale", "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(8, 300, 1);
  const Reconstruction r = ReconstructKeyframes(Observe(w, camera, 0.0, 2), camera);
  REQUIRE(r.segments == 1);
  CHECK(r.segment_reasons == std::vector<std::string>{"first keyframes"});
  for (const KeyframePose& k : r.keyframes) {
    INFO(k.message);
    REQUIRE(k.posed);
    CHECK(k.segment == 0);
    CHECK(k.reprojection_rms_px < 1e-6);
  }
  // The gauge: the first camera is the world, the first two are a unit apart.
  CHECK(r.keyframes[0].T_cam_world.isApprox(Eigen::Isometry3d::Identity(), 1e-12));
  CHECK(r.keyframes[1].T_cam_world.inverse().translation().norm() == Approx(1.0).epsilon(1e-9));
  double rot = 0, trans = 0;
  MotionErrors(w, r, &rot, &trans);
  CHECK(rot < 1e-8);
  CHECK(trans < 1e-7);
}

// Measured (2026-12-17): 0.065 deg and 4.9 % of the first baseline (the gauge's baseline is
// itself measured); without the outliers 0.059 deg and 1.0 %.
TEST_CASE("noisy tracks with gross outliers give the motions to the noise's order", "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(10, 300, 3);
  std::vector<std::vector<Track>> kfs = Observe(w, camera, 0.3, 4);
  // One track in ten is 25 px off in every keyframe (a mismatch).
  for (auto& kf : kfs) {
    for (size_t i = 0; i < kf.size(); i += 10) kf[i].pixel += Eigen::Vector2d(25.0, -18.0);
  }
  const Reconstruction r = ReconstructKeyframes(kfs, camera);
  REQUIRE(r.segments == 1);
  for (const KeyframePose& k : r.keyframes) {
    INFO(k.message);
    REQUIRE(k.posed);
    CHECK(k.reprojection_rms_px < 0.5);
  }
  double rot = 0, trans = 0;
  MotionErrors(w, r, &rot, &trans);
  INFO("rotation " << rot * 180 / M_PI << " deg, translation " << trans << " of the first baseline");
  CHECK(rot * 180.0 / M_PI < 0.1);
  CHECK(trans < 0.07);
}

// Over the keyframes after the first (the gauge): the squared rotation error of each relative to
// the first, in the perturbation R Exp(n), and the variance the covariance predicts for it.
void AddRotationSpread(const World& w, const Reconstruction& r, const PoseCovariance& c, double weight,
                       double* observed, double* predicted) {
  for (size_t k = 1; k < w.T_cam_world.size(); ++k) {
    const Eigen::Matrix3d truth = (w.T_cam_world[k] * w.T_cam_world[0].inverse()).linear();
    const Eigen::Matrix3d got = r.keyframes[k].T_cam_world.linear();
    *observed += weight * core::LogSO3(truth.transpose() * got).squaredNorm();
    const auto K = 6 * static_cast<Eigen::Index>(k);
    *predicted += weight * c.covariance.block<3, 3>(K, K).trace();
  }
}

// The joint covariance of the keyframe poses against their spread over noisy trials: the
// rotations of the keyframes (the first is the gauge: held, zero rows) and the image noise.
TEST_CASE("the bundle adjustment's joint pose covariance predicts the poses' spread", "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(10, 300, 3);
  constexpr int kTrials = 40;
  double predicted = 0.0, observed = 0.0, sigma_px = 0.0;
  for (int t = 0; t < kTrials; ++t) {
    const Reconstruction r = ReconstructKeyframes(Observe(w, camera, 0.3, 100 + static_cast<uint32_t>(t)), camera);
    REQUIRE(r.segments == 1);
    REQUIRE(r.covariances.size() == 1);
    const PoseCovariance& c = r.covariances[0];
    REQUIRE(c.keyframes.size() == w.T_cam_world.size());
    REQUIRE(c.covariance.rows() == 6 * static_cast<Eigen::Index>(c.keyframes.size()));
    CHECK(c.covariance.isApprox(c.covariance.transpose(), 1e-9));
    CHECK(c.covariance.topRows<6>().isZero(0.0));
    CHECK(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(c.covariance).eigenvalues().minCoeff() > -1e-12);
    sigma_px += c.pixel_sigma / kTrials;
    AddRotationSpread(w, r, c, 1.0 / kTrials, &observed, &predicted);
  }
  INFO("rotation variance over the keyframes: predicted " << predicted << ", observed " << observed
                                                           << "; image noise " << sigma_px << " px (true 0.3)");
  CHECK(sigma_px == Approx(0.3).epsilon(0.15));
  CHECK(predicted / observed == Approx(1.0).margin(0.35));
}

// Each track's error a random walk from keyframe to keyframe (0.3 px a step on each axis, as
// a frame-to-frame tracker drifts between its anchors) plus a little independent noise: the
// residuals of one track are correlated across keyframes, which the model sigma^2 S^+
// (independent errors) does not see. Measured (2026-12-17): the model alone predicted 0.55 of
// the rotation variance observed; the track-clustered sandwich with its floor 1.08 (and 1.18
// in the test above, where the errors are independent: the floor overstates by 1 + alpha).
TEST_CASE("the joint pose covariance holds when each track drifts on its own", "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(10, 300, 3);
  constexpr int kTrials = 40;
  double predicted = 0.0, observed = 0.0, model = 0.0;
  for (int t = 0; t < kTrials; ++t) {
    std::vector<std::vector<Track>> kfs = Observe(w, camera, 0.05, 200 + static_cast<uint32_t>(t));
    std::mt19937 rng(300 + static_cast<uint32_t>(t));
    std::normal_distribution<double> n(0.0, 0.3);
    std::vector<Eigen::Vector2d> offset(w.points.size());
    for (Eigen::Vector2d& o : offset) o.setZero();
    for (std::vector<Track>& tracks : kfs) {
      for (Track& track : tracks) {
        offset[static_cast<size_t>(track.id)] += Eigen::Vector2d(n(rng), n(rng));
        track.pixel += offset[static_cast<size_t>(track.id)];
      }
    }
    const Reconstruction r = ReconstructKeyframes(kfs, camera);
    ReconstructionOptions independent;
    independent.independent_errors = true;
    const Reconstruction m = ReconstructKeyframes(kfs, camera, independent);
    REQUIRE(r.segments == 1);
    REQUIRE(r.covariances.size() == 1);
    REQUIRE(m.covariances.size() == 1);
    AddRotationSpread(w, r, r.covariances[0], 1.0 / kTrials, &observed, &predicted);
    double unused = 0.0;  // the same poses' errors as above
    AddRotationSpread(w, r, m.covariances[0], 1.0 / kTrials, &unused, &model);
  }
  INFO("rotation variance over the keyframes: predicted " << predicted << ", observed " << observed
                                                           << "; the independent-error model " << model);
  CHECK(predicted / observed == Approx(1.0).margin(0.35));
  CHECK(model / observed < 0.65);
}

// The camera moving towards the scene brings a later keyframe's centre close to a point that an
// earlier keyframe sees: triangulated from the two, it is thousands of times nearer one than the
// other. Such a point is a false one (the arm moves the camera centimetres, no real point is
// that near it) and is not taken into the structure, as the bundle adjustment would not use
// that observation of it either.
TEST_CASE("a new point far nearer one keyframe than the other is not taken into the structure",
          "[reconstruction]") {
  const CameraModel camera = Camera();
  World w = MakeWorld(3, 300, 5);
  auto pose = [](const Eigen::Vector3d& centre, const Eigen::Vector3d& rotation) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = core::ExpSO3(rotation);
    T.translation() = -T.linear() * centre;
    return T;
  };
  w.T_cam_world = {Eigen::Isometry3d::Identity(), pose({0.05, 0.0, 0.0}, {0.0, 0.02, 0.0}),
                   pose({0.02, 0.01, 0.2}, {0.01, 0.0, 0.0})};
  const std::vector<std::vector<Track>> tracks = Observe(w, camera, 0.0, 6);
  const Reconstruction plain = ReconstructKeyframes(tracks, camera);
  REQUIRE(plain.segments == 1);
  // 0.1 mm in front of the last keyframe's centre; first tracked in the second keyframe.
  const Eigen::Vector3d near = w.T_cam_world[2].inverse() * Eigen::Vector3d(1e-5, -1e-5, 1e-4);
  REQUIRE((w.T_cam_world[2] * near).z() < 1e-3 * (w.T_cam_world[1] * near).z());
  std::vector<std::vector<Track>> with_near = tracks;
  for (int k : {1, 2}) {
    const Eigen::Vector2d px = Project(camera, w.T_cam_world[static_cast<size_t>(k)] * near);
    REQUIRE(px.x() > 0.0);
    REQUIRE(px.y() > 0.0);
    REQUIRE(px.x() < camera.width - 1);
    REQUIRE(px.y() < camera.height - 1);
    with_near[static_cast<size_t>(k)].push_back({300, px});
  }
  const Reconstruction r = ReconstructKeyframes(with_near, camera);
  REQUIRE(r.segments == 1);
  for (const KeyframePose& k : r.keyframes) {
    INFO(k.message);
    CHECK(k.posed);
  }
  CHECK(r.points == plain.points);
}

TEST_CASE("two keyframes from one place do not start a segment", "[reconstruction]") {
  const CameraModel camera = Camera();
  World w = MakeWorld(8, 300, 7);
  // Keyframe 1 where keyframe 0 was, turned by 3 degrees: no baseline, only noise.
  w.T_cam_world[1] = w.T_cam_world[0];
  w.T_cam_world[1].linear() = core::ExpSO3(Eigen::Vector3d(0.0, 0.05, 0.0)) * w.T_cam_world[0].linear();
  w.T_cam_world[1].translation() = core::ExpSO3(Eigen::Vector3d(0.0, 0.05, 0.0)) * w.T_cam_world[0].translation();
  const Reconstruction r = ReconstructKeyframes(Observe(w, camera, 0.3, 8), camera);
  REQUIRE(r.segments >= 1);
  // Keyframe 0 started with a later one instead, and keyframe 1 was posed against it.
  for (const KeyframePose& k : r.keyframes) {
    INFO(k.message);
    CHECK(k.posed);
  }
  double rot = 0, trans = 0;
  MotionErrors(w, r, &rot, &trans);
  CHECK(rot * 180.0 / M_PI < 0.2);
  // Only the pair (0, 1) is refused: ask for it alone.
  const std::vector<std::vector<Track>> pair = {Observe(w, camera, 0.3, 8)[0], Observe(w, camera, 0.3, 8)[1]};
  const Reconstruction p = ReconstructKeyframes(pair, camera);
  CHECK(p.segments == 0);
  CHECK_THAT(p.keyframes[0].message, Catch::Contains("the views are from one place"));
}

TEST_CASE("a keyframe that sees none of the structure starts a new segment and says why",
          "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(8, 400, 5);
  // Keyframes 0-3 see points 0-199, keyframes 4-7 points 200-399.
  const Reconstruction r = ReconstructKeyframes(
      Observe(w, camera, 0.0, 6, {0, 0, 0, 0, 200, 200, 200, 200}, {200, 200, 200, 200, 400, 400, 400, 400}),
      camera);
  REQUIRE(r.segments == 2);
  REQUIRE(r.segment_reasons.size() == 2);
  CHECK_THAT(r.segment_reasons[1], Catch::StartsWith("keyframe 4 could not be posed: 0 structure points seen"));
  for (int k = 0; k < 8; ++k) {
    INFO("keyframe " << k);
    CHECK(r.keyframes[static_cast<size_t>(k)].posed);
    CHECK(r.keyframes[static_cast<size_t>(k)].segment == (k < 4 ? 0 : 1));
  }
  CHECK(r.keyframes[4].T_cam_world.isApprox(Eigen::Isometry3d::Identity(), 1e-12));
  CHECK_THROWS_WITH(ReconstructKeyframes({}, camera, ReconstructionOptions{0.0}), Catch::Contains("inlier_px"));
  CHECK(ReconstructKeyframes({}, camera).segments == 0);
}


// A camera sliding 1.5 m past a long textured wall: each point is seen by a run of keyframes,
// as tracks are.
World MakeCorridor(int keyframes, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  World w;
  for (int i = 0; i < 1500; ++i) {
    w.points.emplace_back(-0.4 + 2.3 * (i + 0.5) / 1500.0 + 0.001 * u(rng), 0.3 * u(rng), 0.7 + 0.2 * u(rng));
  }
  for (int k = 0; k < keyframes; ++k) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    const Eigen::Vector3d centre(1.5 * k / (keyframes - 1), 0.05 * std::sin(0.7 * k), 0.03 * u(rng));
    T.linear() = core::ExpSO3(Eigen::Vector3d(0.06 * u(rng), 0.06 * u(rng), 0.1 * u(rng)));
    T.translation() = -T.linear() * centre;
    w.T_cam_world.push_back(T);
  }
  return w;
}

TEST_CASE("keyframe by keyframe: every keyframe posed as it arrives, the motions to the noise's order",
          "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeCorridor(30, 11);
  const std::vector<std::vector<Track>> kfs = Observe(w, camera, 0.3, 12);
  ReconstructionOptions options;
  SECTION("with a window of moving keyframes, then the whole segment adjusted") {
    options.window_keyframes = 6;
    IncrementalReconstruction inc(camera, options);
    for (size_t k = 0; k < kfs.size(); ++k) {
      CHECK(inc.Add(kfs[k]) == static_cast<int>(k));
      // Once a segment has started, each keyframe is posed when it is added.
      if (k >= 1) {
        INFO("keyframe " << k << ": " << inc.result().keyframes[k].message);
        CHECK(inc.result().keyframes[k].posed);
      }
    }
    REQUIRE(inc.result().segments == 1);
    double rot = 0, trans = 0;
    MotionErrors(w, inc.result(), &rot, &trans);
    INFO("windowed: rotation " << rot * 180 / M_PI << " deg, translation " << trans << " of the first baseline");
    CHECK(rot * 180.0 / M_PI < 0.3);
    CHECK(trans < 0.1);
    // The whole-segment adjustment at the end agrees with the offline reconstruction.
    inc.Finish();
    const Reconstruction offline = ReconstructKeyframes(kfs, camera);
    double rot_off = 0, trans_off = 0, rot_fin = 0, trans_fin = 0;
    MotionErrors(w, offline, &rot_off, &trans_off);
    MotionErrors(w, inc.result(), &rot_fin, &trans_fin);
    INFO("offline " << rot_off * 180 / M_PI << " deg, " << trans_off << "; windowed then finished "
                    << rot_fin * 180 / M_PI << " deg, " << trans_fin);
    CHECK(rot_fin < 1.5 * rot_off + 1e-4);
    CHECK(trans_fin < 1.5 * trans_off + 1e-3);
    options.window_keyframes = 1;
    CHECK_THROWS_WITH(IncrementalReconstruction(camera, options), Catch::Contains("window_keyframes"));
  }
  SECTION("with max_keyframes the oldest are forgotten and the newest still posed as they arrive") {
    options.window_keyframes = 4;
    options.max_keyframes = 8;
    IncrementalReconstruction inc(camera, options);
    for (size_t k = 0; k < kfs.size(); ++k) {
      inc.Add(kfs[k]);
      const Reconstruction& r = inc.result();
      CHECK(static_cast<int>(r.keyframes.size()) == std::min<int>(static_cast<int>(k) + 1, 8));
      CHECK(r.first_keyframe == std::max<int>(0, static_cast<int>(k) - 7));
      if (k >= 1) CHECK(r.keyframes.back().posed);
    }
    CHECK(inc.keyframes() == 30);
    const Reconstruction& r = inc.result();
    REQUIRE(r.segments == 1);
    // The kept keyframes' motions against the truth, the scale from the first kept pair.
    const int f = r.first_keyframe;
    const Eigen::Isometry3d truth01 = w.T_cam_world[static_cast<size_t>(f + 1)] * w.T_cam_world[static_cast<size_t>(f)].inverse();
    const Eigen::Isometry3d got01 = r.keyframes[1].T_cam_world * r.keyframes[0].T_cam_world.inverse();
    const double scale = truth01.translation().norm() / got01.translation().norm();
    for (size_t i = 1; i < r.keyframes.size(); ++i) {
      const Eigen::Isometry3d truth = w.T_cam_world[static_cast<size_t>(f) + i] * w.T_cam_world[static_cast<size_t>(f)].inverse();
      Eigen::Isometry3d got = r.keyframes[i].T_cam_world * r.keyframes[0].T_cam_world.inverse();
      got.translation() *= scale;
      INFO("kept keyframe " << i);
      CHECK(core::RotationAngle(truth.linear().transpose() * got.linear()) * 180.0 / M_PI < 0.3);
      CHECK((truth.translation() - got.translation()).norm() < 0.1 * truth01.translation().norm() + 0.01);
    }
    // The open segment's joint covariance covers the kept keyframes; forgetting the oldest
    // takes its rows and columns out.
    inc.UpdateCovariance();
    REQUIRE(inc.result().covariances.size() == 1);
    PoseCovariance c = inc.result().covariances[0];
    CHECK(c.keyframes.size() == 8);
    CHECK(c.keyframes.front() == f);
    inc.Add(kfs.back());
    REQUIRE(inc.result().covariances.size() == 1);
    const PoseCovariance& after = inc.result().covariances[0];
    REQUIRE(after.keyframes.size() == 7);
    CHECK(after.keyframes.front() == f + 1);
    CHECK(after.covariance.isApprox(c.covariance.bottomRightCorner(42, 42), 1e-12));
    options.max_keyframes = 5;  // below window_keyframes + 2
    CHECK_THROWS_WITH(IncrementalReconstruction(camera, options), Catch::Contains("max_keyframes"));
  }
}

// Keyframe 4 ends the first segment and pairs with none of the next four; the pair (5, 6)
// starts the second, and the keyframes that waited after it (7, 8) are posed in it.
TEST_CASE("the keyframes waiting after a new segment's pair go on in it", "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(9, 600, 5);
  const Reconstruction r = ReconstructKeyframes(
      Observe(w, camera, 0.0, 6, {0, 0, 0, 0, 200, 400, 400, 400, 400}, {200, 200, 200, 200, 400, 600, 600, 600, 600}),
      camera);
  REQUIRE(r.segments == 2);
  CHECK_FALSE(r.keyframes[4].posed);
  CHECK_THAT(r.keyframes[4].message, Catch::Contains("no segment starts here"));
  for (int k = 5; k < 9; ++k) {
    INFO("keyframe " << k << ": " << r.keyframes[static_cast<size_t>(k)].message);
    CHECK(r.keyframes[static_cast<size_t>(k)].posed);
    CHECK(r.keyframes[static_cast<size_t>(k)].segment == 1);
  }
}

TEST_CASE("a keyframe waiting for a segment is not posed until a later one pairs with it", "[reconstruction]") {
  const CameraModel camera = Camera();
  const World w = MakeWorld(4, 300, 1);
  const std::vector<std::vector<Track>> kfs = Observe(w, camera, 0.0, 2);
  IncrementalReconstruction inc(camera);
  inc.Add(kfs[0]);
  CHECK_FALSE(inc.result().keyframes[0].posed);
  CHECK(inc.result().keyframes[0].message.empty());
  CHECK(inc.result().segments == 0);
  inc.Add(kfs[1]);
  CHECK(inc.result().segments == 1);
  CHECK(inc.result().keyframes[0].posed);
  CHECK(inc.result().keyframes[1].posed);
  // Alone, a keyframe can start nothing, and Finish says so.
  IncrementalReconstruction lone(camera);
  lone.Add(kfs[0]);
  lone.Finish();
  CHECK_THAT(lone.result().keyframes[0].message, Catch::Contains("no later keyframe"));
}

}  // namespace
}  // namespace handeye::vision
