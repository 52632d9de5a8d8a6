#include "handeye/vision/renderer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "handeye/core/synthetic.h"
#include "vision_check.h"

namespace handeye::vision {
namespace {

constexpr int kTile = 8;               // pixels per tile side
constexpr int kMaxSupersampling = 8;   // 64 sub-samples per pixel at most
constexpr uint16_t kNoQuad = 0xFFFF;   // id of a sub-sample that hits no quad
constexpr int kMaxQuads = kNoQuad;     // ids 0..65534
// Quads are clipped against this plane in front of the camera (metres), so that a quad
// crossing the image plane still has a finite bounding box in the unit-z plane.
constexpr double kNearM = 1e-4;
// A quad whose homography is this close to singular is seen edge-on: it covers no pixel.
constexpr double kMinAbsDet = 1e-15;
// Finite-difference step (pixels) of the per-pixel ray Jacobian used for the mip level.
constexpr double kJacobianStepPx = 0.5;

// One mip level in the form the inner loop wants.
struct LevelView {
  const float* texels;
  int width, height;
  float scale;  // 2^-L: base texels to level texels
};

// Everything the two passes need about one quad.
struct QuadSetup {
  float h[9];  // row-major H, (a, b, w) = H (x, y, 1): u = a / w, v = b / w texels, w = 1 / z
  float width_texels, height_texels;
  std::vector<LevelView> levels;
};

inline float Bilinear(const LevelView& level, float u, float v) {
  const float x = u * level.scale - 0.5f;
  const float y = v * level.scale - 0.5f;
  // u, v >= 0 so x, y >= -0.5: the shift by one makes the int conversion a floor.
  const int x0 = static_cast<int>(x + 1.0f) - 1;
  const int y0 = static_cast<int>(y + 1.0f) - 1;
  const float fx = x - static_cast<float>(x0);
  const float fy = y - static_cast<float>(y0);
  const int xa = std::min(std::max(x0, 0), level.width - 1);
  const int xb = std::min(std::max(x0 + 1, 0), level.width - 1);
  const int ya = std::min(std::max(y0, 0), level.height - 1);
  const int yb = std::min(std::max(y0 + 1, 0), level.height - 1);
  const float* row_a = level.texels + static_cast<ptrdiff_t>(ya) * level.width;
  const float* row_b = level.texels + static_cast<ptrdiff_t>(yb) * level.width;
  const float top = row_a[xa] + fx * (row_a[xb] - row_a[xa]);
  const float bottom = row_b[xa] + fx * (row_b[xb] - row_b[xa]);
  return top + fy * (bottom - top);
}

// Sutherland-Hodgman clip of a convex polygon (camera frame) against z >= kNearM; returns the
// bounding box of its projection on the unit-z plane, false when nothing is in front.
bool UnitPlaneBounds(const Eigen::Vector3d corners[4], Eigen::Vector2d* lo, Eigen::Vector2d* hi) {
  Eigen::Vector3d clipped[8];
  int n = 0;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d& a = corners[k];
    const Eigen::Vector3d& b = corners[(k + 1) % 4];
    const bool a_in = a.z() >= kNearM;
    const bool b_in = b.z() >= kNearM;
    if (a_in) clipped[n++] = a;
    if (a_in != b_in) clipped[n++] = a + (b - a) * ((kNearM - a.z()) / (b.z() - a.z()));
  }
  if (n == 0) return false;
  *lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  *hi = -*lo;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector2d p = clipped[k].head<2>() / clipped[k].z();
    *lo = lo->cwiseMin(p);
    *hi = hi->cwiseMax(p);
  }
  return true;
}

void CheckQuad(const TexturedQuad& quad, size_t index) {
  const std::string where = "Render: scene quad " + std::to_string(index);
  if (!quad.texture) throw std::invalid_argument(where + " has no texture");
  const GrayImage& image = quad.texture->image;
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height) {
    throw std::invalid_argument(where + ": texture image " + std::to_string(image.width) +
                                " x " + std::to_string(image.height) + " with " +
                                std::to_string(image.pixels.size()) + " pixels");
  }
  if (!(quad.size_x_m > 0.0) || !(quad.size_y_m > 0.0) || !std::isfinite(quad.size_x_m) ||
      !std::isfinite(quad.size_y_m)) {
    throw std::invalid_argument(where + ": size " + std::to_string(quad.size_x_m) + " x " +
                                std::to_string(quad.size_y_m) + " m must be positive");
  }
}

}  // namespace

void RenderOptions::Validate() const {
  std::string problems;
  if (supersampling < 1 || supersampling > kMaxSupersampling) {
    problems += " supersampling " + std::to_string(supersampling) + " outside [1, " +
                std::to_string(kMaxSupersampling) + "];";
  }
  if (!(noise_sigma >= 0.0) || !std::isfinite(noise_sigma)) {
    problems += " noise_sigma " + std::to_string(noise_sigma) + " must be >= 0;";
  }
  if (!(blur_sigma_px >= 0.0) || !std::isfinite(blur_sigma_px)) {
    problems += " blur_sigma_px " + std::to_string(blur_sigma_px) + " must be >= 0;";
  }
  if (!(exposure_gain > 0.0) || !std::isfinite(exposure_gain)) {
    problems += " exposure_gain " + std::to_string(exposure_gain) + " must be positive;";
  }
  if (!problems.empty()) throw std::invalid_argument("RenderOptions:" + problems);
}

Renderer::Renderer(CameraModel camera, RenderOptions options)
    : camera_(std::move(camera)), options_(options) {
  camera_.Validate();
  options_.Validate();
  const int S = options_.supersampling;
  samples_per_pixel_ = S * S;
  const int W = camera_.width, H = camera_.height;
  const size_t pixels = static_cast<size_t>(W) * H;
  ray_x_.resize(pixels * samples_per_pixel_);
  ray_y_.resize(pixels * samples_per_pixel_);
  centre_x_.resize(pixels);
  centre_y_.resize(pixels);
  J_ray_pixel_.resize(pixels);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const size_t p = static_cast<size_t>(y) * W + x;
      for (int j = 0; j < S; ++j) {
        for (int i = 0; i < S; ++i) {
          const Eigen::Vector2d pixel(x + (i + 0.5) / S - 0.5, y + (j + 0.5) / S - 0.5);
          const Eigen::Vector3d ray = Unproject(camera_, pixel);
          const size_t s = p * samples_per_pixel_ + static_cast<size_t>(j) * S + i;
          ray_x_[s] = static_cast<float>(ray.x());
          ray_y_[s] = static_cast<float>(ray.y());
        }
      }
      const Eigen::Vector3d c = Unproject(camera_, Eigen::Vector2d(x, y));
      const Eigen::Vector2d dx = (Unproject(camera_, Eigen::Vector2d(x + kJacobianStepPx, y)) -
                                  Unproject(camera_, Eigen::Vector2d(x - kJacobianStepPx, y)))
                                     .head<2>() / (2.0 * kJacobianStepPx);
      const Eigen::Vector2d dy = (Unproject(camera_, Eigen::Vector2d(x, y + kJacobianStepPx)) -
                                  Unproject(camera_, Eigen::Vector2d(x, y - kJacobianStepPx)))
                                     .head<2>() / (2.0 * kJacobianStepPx);
      centre_x_[p] = static_cast<float>(c.x());
      centre_y_[p] = static_cast<float>(c.y());
      J_ray_pixel_[p] = Eigen::Vector4d(dx.x(), dy.x(), dx.y(), dy.y()).cast<float>();
    }
  }
  for (int ty = 0; ty < H; ty += kTile) {
    for (int tx = 0; tx < W; tx += kTile) {
      Tile tile{tx, ty, std::min(tx + kTile, W), std::min(ty + kTile, H),
                std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity()};
      for (int y = tile.y0; y < tile.y1; ++y) {
        const size_t begin = (static_cast<size_t>(y) * W + tile.x0) * samples_per_pixel_;
        const size_t end = (static_cast<size_t>(y) * W + tile.x1) * samples_per_pixel_;
        for (size_t s = begin; s < end; ++s) {
          tile.min_x = std::min(tile.min_x, ray_x_[s]);
          tile.max_x = std::max(tile.max_x, ray_x_[s]);
          tile.min_y = std::min(tile.min_y, ray_y_[s]);
          tile.max_y = std::max(tile.max_y, ray_y_[s]);
        }
      }
      tiles_.push_back(tile);
    }
  }
}

GrayImage Renderer::Render(const Scene& scene, const Eigen::Isometry3d& T_cam_ref,
                           uint64_t noise_seed) const {
  if (scene.quads.size() > static_cast<size_t>(kMaxQuads)) {
    throw std::invalid_argument("Render: " + std::to_string(scene.quads.size()) +
                                " quads, at most " + std::to_string(kMaxQuads));
  }
  const int W = camera_.width, H = camera_.height;
  const int S = options_.supersampling;
  const int SS = samples_per_pixel_;
  const size_t pixels = static_cast<size_t>(W) * H;

  // Textures without a pyramid get one for this call only.
  std::vector<Texture> built;
  built.reserve(scene.quads.size());
  std::vector<QuadSetup> setups(scene.quads.size());
  std::vector<bool> visible(scene.quads.size(), false);
  std::vector<float> depth(pixels * SS, 0.0f);  // 1 / z of the nearest hit; 0 = none
  std::vector<uint16_t> ids(pixels * SS, kNoQuad);

  // Pass 1: visibility. For each quad, every sub-sample of the tiles its projection may touch.
  for (size_t q = 0; q < scene.quads.size(); ++q) {
    const TexturedQuad& quad = scene.quads[q];
    CheckQuad(quad, q);
    const Texture* texture = quad.texture.get();
    if (texture->mips.empty()) {
      built.push_back(MakeTexture(texture->image));
      texture = &built.back();
    }
    const Eigen::Isometry3d T_cam_quad = T_cam_ref * quad.T_ref_quad;
    const double tw = texture->mips[0].width, th = texture->mips[0].height;
    // p_cam = M (u, v, 1) for texel coordinates (u, v); a ray (x, y, 1) = p_cam / z, so
    // M^-1 (x, y, 1) = (u, v, 1) / z.
    Eigen::Matrix3d M;
    M.col(0) = T_cam_quad.linear().col(0) * (quad.size_x_m / tw);
    M.col(1) = T_cam_quad.linear().col(1) * (quad.size_y_m / th);
    M.col(2) = T_cam_quad.translation();
    if (std::abs(M.determinant()) < kMinAbsDet) continue;
    const Eigen::Matrix3d Hd = M.inverse();
    const Eigen::Vector3d corners[4] = {M * Eigen::Vector3d(0, 0, 1), M * Eigen::Vector3d(tw, 0, 1),
                                        M * Eigen::Vector3d(tw, th, 1),
                                        M * Eigen::Vector3d(0, th, 1)};
    Eigen::Vector2d lo, hi;
    if (!UnitPlaneBounds(corners, &lo, &hi)) continue;
    QuadSetup& setup = setups[q];
    for (int k = 0; k < 9; ++k) setup.h[k] = static_cast<float>(Hd(k / 3, k % 3));
    setup.width_texels = static_cast<float>(tw);
    setup.height_texels = static_cast<float>(th);
    for (size_t L = 0; L < texture->mips.size(); ++L) {
      const MipLevel& m = texture->mips[L];
      setup.levels.push_back(LevelView{m.texels.data(), m.width, m.height,
                                       std::ldexp(1.0f, -static_cast<int>(L))});
    }
    visible[q] = true;

    const float h00 = setup.h[0], h01 = setup.h[1], h02 = setup.h[2];
    const float h10 = setup.h[3], h11 = setup.h[4], h12 = setup.h[5];
    const float h20 = setup.h[6], h21 = setup.h[7], h22 = setup.h[8];
    const float fw = setup.width_texels, fh = setup.height_texels;
    const uint16_t id = static_cast<uint16_t>(q);
    for (const Tile& tile : tiles_) {
      if (tile.max_x < lo.x() || tile.min_x > hi.x() || tile.max_y < lo.y() ||
          tile.min_y > hi.y()) {
        continue;
      }
      for (int y = tile.y0; y < tile.y1; ++y) {
        const size_t begin = (static_cast<size_t>(y) * W + tile.x0) * SS;
        const size_t end = (static_cast<size_t>(y) * W + tile.x1) * SS;
        const float* rx = ray_x_.data();
        const float* ry = ray_y_.data();
        float* d = depth.data();
        uint16_t* ident = ids.data();
        for (size_t s = begin; s < end; ++s) {
          const float x = rx[s], yy = ry[s];
          const float w = h20 * x + h21 * yy + h22;
          const float a = h00 * x + h01 * yy + h02;
          const float b = h10 * x + h11 * yy + h12;
          // w > d[s] >= 0: in front and nearer than what is there.
          const bool hit = (w > d[s]) & (a >= 0.0f) & (a < fw * w) & (b >= 0.0f) & (b < fh * w);
          d[s] = hit ? w : d[s];
          ident[s] = hit ? id : ident[s];
        }
      }
    }
  }

  // Pass 2: shading. Per pixel, the mip level of each quad it sees is chosen once, from the
  // texel footprint of one sub-sample (the pixel's footprint over S).
  const float background = static_cast<float>(scene.background);
  const float gain = static_cast<float>(options_.exposure_gain);
  const float inv_samples = 1.0f / static_cast<float>(SS);
  const float log2_s = std::log2(static_cast<float>(S));
  cv::Mat radiance(H, W, CV_32F);
  float* out = radiance.ptr<float>(0);  // continuous: a fresh Mat
  for (size_t p = 0; p < pixels; ++p) {
    const uint16_t* pid = &ids[p * SS];
    float sum = 0.0f;
    int cached = -1;
    const QuadSetup* setup = nullptr;
    int level0 = 0, level1 = 0;
    float blend = 0.0f;
    for (int k = 0; k < SS; ++k) {
      const uint16_t id = pid[k];
      if (id == kNoQuad) {
        sum += background;
        continue;
      }
      if (id != cached) {
        cached = id;
        setup = &setups[id];
        HANDEYE_VISION_CHECK(visible[id], "a sub-sample hit a quad that was skipped");
        const float* h = setup->h;
        const float cx = centre_x_[p], cy = centre_y_[p];
        const float w = h[6] * cx + h[7] * cy + h[8];
        const float u = (h[0] * cx + h[1] * cy + h[2]) / w;
        const float v = (h[3] * cx + h[4] * cy + h[5]) / w;
        // d(u, v) / d(ray) at the centre, times d(ray) / d(pixel).
        const float du_dx = (h[0] - u * h[6]) / w, du_dy = (h[1] - u * h[7]) / w;
        const float dv_dx = (h[3] - v * h[6]) / w, dv_dy = (h[4] - v * h[7]) / w;
        const Eigen::Vector4f& J = J_ray_pixel_[p];  // (dx/dpx, dx/dpy, dy/dpx, dy/dpy)
        const float du_px = du_dx * J[0] + du_dy * J[2], du_py = du_dx * J[1] + du_dy * J[3];
        const float dv_px = dv_dx * J[0] + dv_dy * J[2], dv_py = dv_dx * J[1] + dv_dy * J[3];
        const float rho2 = std::max(du_px * du_px + dv_px * dv_px, du_py * du_py + dv_py * dv_py);
        const float lod = 0.5f * std::log2(std::max(rho2, 1e-20f)) - log2_s;
        const int last = static_cast<int>(setup->levels.size()) - 1;
        if (!(lod > 0.0f)) {
          level0 = level1 = 0;
          blend = 0.0f;
        } else if (lod >= static_cast<float>(last)) {
          level0 = level1 = last;
          blend = 0.0f;
        } else {
          level0 = static_cast<int>(lod);
          level1 = level0 + 1;
          blend = lod - static_cast<float>(level0);
        }
      }
      const size_t s = p * SS + k;
      const float* h = setup->h;
      const float x = ray_x_[s], y = ray_y_[s];
      const float inv_w = 1.0f / (h[6] * x + h[7] * y + h[8]);
      const float u = (h[0] * x + h[1] * y + h[2]) * inv_w;
      const float v = (h[3] * x + h[4] * y + h[5]) * inv_w;
      float value = Bilinear(setup->levels[level0], u, v);
      if (blend > 0.0f) value += blend * (Bilinear(setup->levels[level1], u, v) - value);
      sum += value;
    }
    out[p] = sum * inv_samples * gain;
  }

  if (options_.blur_sigma_px > 0.0) {
    cv::GaussianBlur(radiance, radiance, cv::Size(0, 0), options_.blur_sigma_px,
                     options_.blur_sigma_px, cv::BORDER_REPLICATE);
  }

  GrayImage image;
  image.width = W;
  image.height = H;
  image.pixels.resize(pixels);
  uint64_t state = noise_seed;
  const double sigma = options_.noise_sigma;
  const float* r = radiance.ptr<float>(0);
  for (size_t p = 0; p < pixels; p += 2) {
    // Box-Muller: one pair of independent normals per two uniforms.
    double n0 = 0.0, n1 = 0.0;
    if (sigma > 0.0) {
      const double u1 = 1.0 - core::Uniform01(&state);
      const double u2 = core::Uniform01(&state);
      const double radius = sigma * std::sqrt(-2.0 * std::log(u1));
      n0 = radius * std::cos(2.0 * M_PI * u2);
      n1 = radius * std::sin(2.0 * M_PI * u2);
    }
    image.pixels[p] = static_cast<uint8_t>(std::clamp(std::lround(r[p] + n0), 0L, 255L));
    if (p + 1 < pixels) {
      image.pixels[p + 1] = static_cast<uint8_t>(std::clamp(std::lround(r[p + 1] + n1), 0L, 255L));
    }
  }
  return image;
}

}  // namespace handeye::vision
