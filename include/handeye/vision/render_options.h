#pragma once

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

}  // namespace handeye::vision
