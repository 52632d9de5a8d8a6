#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/camera_model.h"
#include "handeye/vision/image.h"
#include "handeye/vision/render_options.h"
#include "handeye/vision/scene.h"

namespace handeye::vision {

/// Renders a Scene as the camera sees it, with multisample anti-aliasing. Visibility is
/// resolved per sub-sample: supersampling^2 sub-samples per pixel on a regular grid (offsets
/// (k + 1/2) / S - 1/2 pixel), each the ray through the lens distortion (the pixel centre's
/// ray undistorted once per camera, at construction, and its Jacobian for the sub-pixel
/// offsets: off the exact ray by under 1e-4 pixel for a webcam lens) intersected with every
/// quad's plane through the quad's 3x3 homography from the unit-z plane to texels; the
/// nearest hit wins. Shading is per pixel and
/// visible quad: one trilinear mip-mapped texture sample at the centroid of the sub-samples the
/// quad covers (the pixel centre when it covers all), the level chosen from the pixel's texel
/// footprint there, weighted by the quad's share of the sub-samples. So quad edges and
/// occlusion boundaries are anti-aliased by the sub-samples and texture detail by the mip
/// filter. Then exposure gain, blur, seeded Gaussian noise, rounding and clamping to 0..255.
/// Deterministic: same inputs and seed, same bytes. Single-threaded; a Renderer is immutable
/// after construction, so Render may run concurrently. Work is done per tile of pixels, for
/// the quads that may hit one of the tile's rays and are not behind a quad covering them all;
/// a tile covered by one quad is shaded without the per-sub-sample visibility test.
class Renderer {
 public:
  /// Validates both (std::invalid_argument) and precomputes the pixel rays and tile bounds.
  Renderer(CameraModel camera, RenderOptions options);

  /// The image of `scene` from a camera at T_cam_ref (pose of ref in cam); exposure_scale
  /// multiplies options().exposure_gain for this frame (exposure flicker). Throws
  /// std::invalid_argument naming the quad index for a quad without texture or with a
  /// non-positive size, and for an exposure_scale that is not positive and finite.
  GrayImage Render(const Scene& scene, const Eigen::Isometry3d& T_cam_ref, uint64_t noise_seed,
                   double exposure_scale = 1.0) const;

  const CameraModel& camera() const { return camera_; }
  const RenderOptions& options() const { return options_; }

 private:
  CameraModel camera_;
  RenderOptions options_;
  int samples_per_pixel_ = 0;
  /// Offsets (k + 1/2) / S - 1/2 of the sub-samples from the pixel centre, pixels, k < S.
  float sub_offsets_[8] = {};
  /// Per pixel, in the tiles' order (rows of the tile, pixels of a row), so that a tile's
  /// pixels are contiguous: the undistorted ray (x, y, 1) of its centre and the Jacobian
  /// d(ray x, y) / d(pixel x, y), row-major. The sub-sample rays are the centre ray plus the
  /// Jacobian times their offsets, made per tile in Render (storing them took 8 bytes per
  /// sub-sample, 22 MB at 640 x 480 and S = 3, streamed from memory every frame).
  std::vector<float> centre_x_, centre_y_;
  std::vector<Eigen::Vector4f> J_ray_pixel_;
  /// Tiles of kTile x kTile pixels: the bounding box of their sub-sample rays.
  struct Tile {
    int x0, y0, x1, y1;  ///< pixel range [x0, x1) x [y0, y1)
    size_t pixel_offset;  ///< index of the tile's first pixel in centre_x_, centre_y_, J_ray_pixel_
    float min_x, max_x, min_y, max_y;
  };
  std::vector<Tile> tiles_;
  /// Standard normal quantiles at the midpoints of kSize equal bins, linearly interpolated:
  /// one uniform draw per noise sample, about 5x cheaper than Box-Muller; the distribution is
  /// the normal's up to the bins' resolution, clipped beyond +-3.84 sigma (variance 0.9998).
  struct NormalQuantileTable {
    static constexpr int kSize = 8192;
    float table[kSize];
    float operator()(double uniform01) const {
      const double x = uniform01 * kSize - 0.5;
      if (x <= 0.0) return table[0];
      if (x >= kSize - 1) return table[kSize - 1];
      const int i = static_cast<int>(x);
      const float f = static_cast<float>(x - i);
      return table[i] + f * (table[i + 1] - table[i]);
    }
  };
  NormalQuantileTable normal_quantile_;
};

}  // namespace handeye::vision
