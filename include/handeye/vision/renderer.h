#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"
#include "handeye/vision/scene.h"

namespace handeye::vision {

/// Image formation of the synthetic camera.
struct RenderOptions {
  int supersampling = 3;        ///< sub-samples per pixel and axis (anti-aliasing), 1..8
  double noise_sigma = 2.0;     ///< additive Gaussian noise, grey levels (1 sigma)
  double blur_sigma_px = 0.0;   ///< Gaussian blur (defocus), pixels; 0 for none
  double exposure_gain = 1.0;   ///< multiplies the radiance before blur and noise

  /// Throws std::invalid_argument naming the field and value.
  void Validate() const;
};

/// Renders a Scene as the camera sees it. Each pixel is the mean of supersampling^2 sub-samples
/// on a regular grid (offsets (k + 1/2) / S - 1/2 pixel), each the ray through the lens
/// distortion (undistorted once per camera, at construction) intersected with every quad's
/// plane by the quad's 3x3 homography from the unit-z plane to texels; the nearest hit wins.
/// Texture sampling is trilinear on the mip pyramid, with the level chosen per pixel and quad
/// from the texel footprint of one sub-sample. Then exposure gain, blur, seeded Gaussian noise,
/// rounding and clamping to 0..255. Deterministic: same inputs and seed, same bytes.
/// Single-threaded; a Renderer is immutable after construction, so Render may run concurrently.
class Renderer {
 public:
  /// Validates both (std::invalid_argument) and precomputes the sub-sample rays.
  Renderer(CameraModel camera, RenderOptions options);

  /// The image of `scene` from a camera at T_cam_ref (pose of ref in cam). Throws
  /// std::invalid_argument naming the quad index for a quad without texture or with a
  /// non-positive size.
  GrayImage Render(const Scene& scene, const Eigen::Isometry3d& T_cam_ref,
                   uint64_t noise_seed) const;

  const CameraModel& camera() const { return camera_; }
  const RenderOptions& options() const { return options_; }

 private:
  CameraModel camera_;
  RenderOptions options_;
  int samples_per_pixel_ = 0;
  /// Undistorted ray (x, y, 1) of sub-sample k of pixel p at index p * samples_per_pixel_ + k.
  std::vector<float> ray_x_, ray_y_;
  /// Per pixel: the ray of its centre and the Jacobian d(ray x, y) / d(pixel x, y), row-major.
  std::vector<float> centre_x_, centre_y_;
  std::vector<Eigen::Vector4f> J_ray_pixel_;
  /// Tiles of kTile x kTile pixels: the bounding box of their sub-sample rays.
  struct Tile {
    int x0, y0, x1, y1;  ///< pixel range [x0, x1) x [y0, y1)
    float min_x, max_x, min_y, max_y;
  };
  std::vector<Tile> tiles_;
};

}  // namespace handeye::vision
