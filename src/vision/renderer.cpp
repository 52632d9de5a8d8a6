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

namespace handeye::vision {
namespace {

constexpr int kTile = 8;               // pixels per tile side
constexpr int kMaxSupersampling = 8;   // 64 sub-samples per pixel at most
constexpr int32_t kNoSetup = -1;      // id of a sub-sample that hits no quad
constexpr int kMaxQuads = 1 << 30;
// Quads are clipped against this plane in front of the camera (metres), so that a quad
// crossing the image plane still has a finite bounding box in the unit-z plane.
constexpr double kNearM = 1e-4;
// A quad whose homography is this close to singular is seen edge-on: it covers no pixel.
constexpr double kMinAbsDet = 1e-15;
// Finite-difference step (pixels) of the per-pixel ray Jacobian used for the mip level.
constexpr double kJacobianStepPx = 0.5;
constexpr float kMinLevelBlend = 1.0f / 64.0f;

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
  float lo_x, lo_y, hi_x, hi_y;  // bounding box of the projection on the unit-z plane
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

// Round half up after clamping to 0..255 (the value is never negative when rounded).
inline uint8_t Quantise(float value) {
  return static_cast<uint8_t>(std::min(std::max(value, 0.0f), 255.0f) + 0.5f);
}

// log2 for the mip level: exponent plus the least-squares cubic in the mantissa (error below
// 0.0014, ample for a level blend weight), as std::log2f took a tenth of the frame.
inline float FastLog2(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof bits);
  const int exponent = static_cast<int>((bits >> 23) & 0xFF) - 127;
  bits = (bits & 0x007FFFFFu) | 0x3F800000u;
  float m;
  std::memcpy(&m, &bits, sizeof m);  // in [1, 2)
  return static_cast<float>(exponent) + (-2.1338866f + (3.0108510f + (-1.0295584f + 0.15392465f * m) * m) * m);
}

// Trilinear sample of the quad's texture where the ray (x, y, 1) hits it, at the mip level of
// the pixel footprint there: J = d(ray x, y) / d(pixel x, y) as (xx, xy, yx, yy).
inline float Shade(const QuadSetup& setup, float x, float y, const Eigen::Vector4f& J) {
  const float* h = setup.h;
  const float w = h[6] * x + h[7] * y + h[8];
  const float inv_w = 1.0f / w;
  // The shading point may sit a rounding error outside the quad: clamp into the texture.
  const float u = std::min(std::max((h[0] * x + h[1] * y + h[2]) * inv_w, 0.0f), setup.width_texels);
  const float v = std::min(std::max((h[3] * x + h[4] * y + h[5]) * inv_w, 0.0f), setup.height_texels);
  // d(u, v) / d(ray), then times d(ray) / d(pixel).
  const float du_dx = (h[0] - u * h[6]) * inv_w, du_dy = (h[1] - u * h[7]) * inv_w;
  const float dv_dx = (h[3] - v * h[6]) * inv_w, dv_dy = (h[4] - v * h[7]) * inv_w;
  const float du_px = du_dx * J[0] + du_dy * J[2], du_py = du_dx * J[1] + du_dy * J[3];
  const float dv_px = dv_dx * J[0] + dv_dy * J[2], dv_py = dv_dx * J[1] + dv_dy * J[3];
  const float rho2 = std::max(du_px * du_px + dv_px * dv_px, du_py * du_py + dv_py * dv_py);
  const float lod = 0.5f * FastLog2(std::max(rho2, 1e-20f));
  const int last = static_cast<int>(setup.levels.size()) - 1;
  if (!(lod > 0.0f)) return Bilinear(setup.levels[0], u, v);
  if (lod >= static_cast<float>(last)) return Bilinear(setup.levels[last], u, v);
  const int level = static_cast<int>(lod);
  const float blend = lod - static_cast<float>(level);
  // Within 1/64 of a level the other level is skipped: it would move the value by at most
  // 1/64 of the two levels' difference, and it saves half the texel reads.
  if (blend < kMinLevelBlend) return Bilinear(setup.levels[level], u, v);
  if (blend > 1.0f - kMinLevelBlend) return Bilinear(setup.levels[level + 1], u, v);
  const float fine = Bilinear(setup.levels[level], u, v);
  return fine + blend * (Bilinear(setup.levels[level + 1], u, v) - fine);
}

// Depth test of n sub-samples against one quad: where the ray hits the quad nearer than the
// current 1 / z in d, d and id take the hit. Built for AVX2 as well where the CPU has it (the
// loop vectorises; 8 lanes instead of SSE2's 4), chosen at load time.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx2", "default")))
#endif
void Visibility(const QuadSetup& setup, int32_t q, const float* __restrict rx,
                const float* __restrict ry, int n, float* __restrict d,
                int32_t* __restrict id) {
  const float h00 = setup.h[0], h01 = setup.h[1], h02 = setup.h[2];
  const float h10 = setup.h[3], h11 = setup.h[4], h12 = setup.h[5];
  const float h20 = setup.h[6], h21 = setup.h[7], h22 = setup.h[8];
  const float fw = setup.width_texels, fh = setup.height_texels;
  for (int s = 0; s < n; ++s) {
    const float x = rx[s], y = ry[s];
    const float w = h20 * x + h21 * y + h22;
    const float a = h00 * x + h01 * y + h02;
    const float b = h10 * x + h11 * y + h12;
    // w > d[s] >= 0: in front and nearer than what is there.
    const bool hit = (w > d[s]) & (a >= 0.0f) & (a < fw * w) & (b >= 0.0f) & (b < fh * w);
    d[s] = hit ? w : d[s];
    id[s] = hit ? q : id[s];
  }
}

// The sub-sample rays of n consecutive pixels (in the tiles' order), sub-samples of a pixel
// contiguous: the pixel's centre ray plus its ray Jacobian times the sub-sample's offset from
// the centre. The linearisation is off the exact undistorted ray by the distortion's second
// order over a third of a pixel: at most 5e-5 pixel over a 640 x 480 webcam lens (k1 = -0.12,
// k2 = 0.05), below the float rounding of the rays' 2e-5 pixel. The constructor and
// Render both use this function, so the tile bounds contain exactly these rays.
void SubSampleRays(const float* cx, const float* cy, const Eigen::Vector4f* J, int n,
                   const float* offsets, int S, float* __restrict rx, float* __restrict ry) {
  for (int p = 0; p < n; ++p) {
    const Eigen::Vector4f& Jp = J[p];
    for (int j = 0; j < S; ++j) {
      const float oy = offsets[j];
      const float base_x = cx[p] + Jp[1] * oy, base_y = cy[p] + Jp[3] * oy;
      for (int i = 0; i < S; ++i) {
        const float ox = offsets[i];
        *rx++ = base_x + Jp[0] * ox;
        *ry++ = base_y + Jp[2] * ox;
      }
    }
  }
}

// What one quad does to a whole tile, from its five hit conditions w > 0, a >= 0, a < fw w,
// b >= 0, b < fh w (Visibility). Each is linear in the ray (x, y), so over the tile's ray
// bounding box its extremes are at the box's corners: a condition false at all four corners
// is false for every sub-sample (the quad misses the tile), all true at all corners means
// the quad covers every sub-sample. The margins absorb the float rounding of Visibility.
enum class TileCover { kMisses, kPartly, kCovers };
struct TileTest {
  TileCover cover;
  double min_w, max_w;  // 1 / z over the box's corners (the extremes over the tile)
  double w_scale;       // magnitude of the terms of w, for the depth comparison's margin
};

// Relative rounding margin of a float evaluation of the hit conditions (a few float ulps,
// 1e-7 each, of the largest term would do; this is hundreds of times that and still leaves
// only tiles within 1e-4 of an edge to the per-sub-sample test).
constexpr double kCoverMargin = 1e-4;

TileTest TestTile(const float h[9], float fw, float fh, float min_x, float max_x, float min_y,
                  float max_y) {
  const double xs[4] = {min_x, max_x, min_x, max_x};
  const double ys[4] = {min_y, min_y, max_y, max_y};
  bool all_false[5] = {true, true, true, true, true};
  bool all_true = true;
  TileTest test{TileCover::kPartly, std::numeric_limits<double>::infinity(),
                -std::numeric_limits<double>::infinity(), 0.0};
  for (int c = 0; c < 4; ++c) {
    const double x = xs[c], y = ys[c];
    const double w = h[6] * x + h[7] * y + h[8];
    const double a = h[0] * x + h[1] * y + h[2];
    const double b = h[3] * x + h[4] * y + h[5];
    const double sw = std::abs(h[6] * x) + std::abs(h[7] * y) + std::abs(h[8]);
    const double sa = std::abs(h[0] * x) + std::abs(h[1] * y) + std::abs(h[2]);
    const double sb = std::abs(h[3] * x) + std::abs(h[4] * y) + std::abs(h[5]);
    const double value[5] = {w, a, fw * w - a, b, fh * w - b};
    const double margin[5] = {kCoverMargin * sw, kCoverMargin * sa,
                              kCoverMargin * (fw * sw + sa), kCoverMargin * sb,
                              kCoverMargin * (fh * sw + sb)};
    for (int i = 0; i < 5; ++i) {
      all_false[i] = all_false[i] && value[i] < -margin[i];
      all_true = all_true && value[i] > margin[i];
    }
    test.min_w = std::min(test.min_w, w);
    test.max_w = std::max(test.max_w, w);
    test.w_scale = std::max(test.w_scale, sw);
  }
  for (int i = 0; i < 5; ++i) {
    if (all_false[i]) test.cover = TileCover::kMisses;
  }
  if (test.cover != TileCover::kMisses && all_true) test.cover = TileCover::kCovers;
  return test;
}

// Inverse of the standard normal CDF by Newton's method on 0.5 erfc(-z / sqrt 2).
double InverseNormalCdf(double p) {
  double z = 0.0;
  for (int k = 0; k < 100; ++k) {
    const double f = 0.5 * std::erfc(-z / std::sqrt(2.0)) - p;
    const double density = std::exp(-0.5 * z * z) / std::sqrt(2.0 * M_PI);
    const double step = f / density;
    z -= step;
    if (std::abs(step) < 1e-13) break;
  }
  return z;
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
  for (int k = 0; k < NormalQuantileTable::kSize; ++k) {
    normal_quantile_.table[k] =
        static_cast<float>(InverseNormalCdf((k + 0.5) / NormalQuantileTable::kSize));
  }
  centre_x_.resize(pixels);
  centre_y_.resize(pixels);
  J_ray_pixel_.resize(pixels);
  for (int k = 0; k < S; ++k) sub_offsets_[k] = static_cast<float>((k + 0.5) / S - 0.5);
  std::vector<float> rx(static_cast<size_t>(kTile) * kTile * samples_per_pixel_);
  std::vector<float> ry(rx.size());
  size_t p = 0;  // tile-major pixel index
  for (int ty = 0; ty < H; ty += kTile) {
    for (int tx = 0; tx < W; tx += kTile) {
      Tile tile{tx, ty, std::min(tx + kTile, W), std::min(ty + kTile, H), p,
                std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity()};
      for (int y = tile.y0; y < tile.y1; ++y) {
        for (int x = tile.x0; x < tile.x1; ++x, ++p) {
          const Eigen::Vector3d c = Unproject(camera_, Eigen::Vector2d(x, y));
          const Eigen::Vector2d dx =
              (Unproject(camera_, Eigen::Vector2d(x + kJacobianStepPx, y)) -
               Unproject(camera_, Eigen::Vector2d(x - kJacobianStepPx, y)))
                  .head<2>() / (2.0 * kJacobianStepPx);
          const Eigen::Vector2d dy =
              (Unproject(camera_, Eigen::Vector2d(x, y + kJacobianStepPx)) -
               Unproject(camera_, Eigen::Vector2d(x, y - kJacobianStepPx)))
                  .head<2>() / (2.0 * kJacobianStepPx);
          centre_x_[p] = static_cast<float>(c.x());
          centre_y_[p] = static_cast<float>(c.y());
          J_ray_pixel_[p] = Eigen::Vector4d(dx.x(), dy.x(), dx.y(), dy.y()).cast<float>();
        }
      }
      // The bounds of exactly the rays Render will generate.
      const int n = static_cast<int>(p - tile.pixel_offset);
      SubSampleRays(centre_x_.data() + tile.pixel_offset, centre_y_.data() + tile.pixel_offset,
                    J_ray_pixel_.data() + tile.pixel_offset, n, sub_offsets_, S, rx.data(),
                    ry.data());
      for (int k = 0; k < n * samples_per_pixel_; ++k) {
        tile.min_x = std::min(tile.min_x, rx[k]);
        tile.max_x = std::max(tile.max_x, rx[k]);
        tile.min_y = std::min(tile.min_y, ry[k]);
        tile.max_y = std::max(tile.max_y, ry[k]);
      }
      tiles_.push_back(tile);
    }
  }
}

GrayImage Renderer::Render(const Scene& scene, const Eigen::Isometry3d& T_cam_ref,
                           uint64_t noise_seed, double exposure_scale) const {
  if (!(exposure_scale > 0.0) || !std::isfinite(exposure_scale)) {
    throw std::invalid_argument("Render: exposure_scale " + std::to_string(exposure_scale) +
                                " must be positive");
  }
  if (scene.quads.size() > static_cast<size_t>(kMaxQuads)) {
    throw std::invalid_argument("Render: " + std::to_string(scene.quads.size()) +
                                " quads, at most " + std::to_string(kMaxQuads));
  }
  const int W = camera_.width, H = camera_.height;
  const int SS = samples_per_pixel_;
  const size_t pixels = static_cast<size_t>(W) * H;

  // Per quad: homography, texel size, mip levels and the bounding box of its projection on the
  // unit-z plane. Textures without a pyramid get one for this call only.
  std::vector<Texture> built;
  built.reserve(scene.quads.size());
  std::vector<QuadSetup> setups;
  setups.reserve(scene.quads.size());
  std::vector<int32_t> setup_quad;  // scene index of each setup, for the messages
  for (size_t q = 0; q < scene.quads.size(); ++q) {
    const TexturedQuad& quad = scene.quads[q];
    CheckQuad(quad, q);
    const Texture* texture = quad.texture.get();
    if (texture->mips.empty()) {
      built.push_back(MakeTexture(texture->image));
      texture = &built.back();
    }
    const Eigen::Isometry3d T_cam_quad = T_cam_ref * quad.T_ref_quad;
    // The camera centre on the +z side sees the back of the quad.
    const double camera_z_quad = -T_cam_quad.linear().col(2).dot(T_cam_quad.translation());
    if (!quad.two_sided && camera_z_quad >= 0.0) continue;
    const double tw = texture->mips[0].width, th = texture->mips[0].height;
    // p_cam = M (u, v, 1) for texel coordinates (u, v); a ray (x, y, 1) = p_cam / z, so
    // M^-1 (x, y, 1) = (u, v, 1) / z.
    Eigen::Matrix3d M;
    M.col(0) = T_cam_quad.linear().col(0) * (quad.size_x_m / tw);
    M.col(1) = T_cam_quad.linear().col(1) * (quad.size_y_m / th);
    M.col(2) = T_cam_quad.translation();
    if (std::abs(M.determinant()) < kMinAbsDet) continue;
    const Eigen::Vector3d corners[4] = {M * Eigen::Vector3d(0, 0, 1), M * Eigen::Vector3d(tw, 0, 1),
                                        M * Eigen::Vector3d(tw, th, 1),
                                        M * Eigen::Vector3d(0, th, 1)};
    Eigen::Vector2d lo, hi;
    if (!UnitPlaneBounds(corners, &lo, &hi)) continue;
    QuadSetup setup;
    const Eigen::Matrix3d Hd = M.inverse();
    for (int k = 0; k < 9; ++k) setup.h[k] = static_cast<float>(Hd(k / 3, k % 3));
    setup.width_texels = static_cast<float>(tw);
    setup.height_texels = static_cast<float>(th);
    setup.lo_x = static_cast<float>(lo.x());
    setup.lo_y = static_cast<float>(lo.y());
    setup.hi_x = static_cast<float>(hi.x());
    setup.hi_y = static_cast<float>(hi.y());
    for (size_t L = 0; L < texture->mips.size(); ++L) {
      const MipLevel& m = texture->mips[L];
      setup.levels.push_back(LevelView{m.texels.data(), m.width, m.height,
                                       std::ldexp(1.0f, -static_cast<int>(L))});
    }
    setups.push_back(std::move(setup));
  }

  const float background = static_cast<float>(scene.background);
  cv::Mat radiance(H, W, CV_32F);
  float* out = radiance.ptr<float>(0);  // continuous: a fresh Mat
  // Tile-local buffers: the sub-sample rays, 1 / z of the nearest hit (0 = none) and its
  // setup index.
  const size_t max_tile_samples = static_cast<size_t>(kTile) * kTile * SS;
  std::vector<float> tile_rx(max_tile_samples), tile_ry(max_tile_samples);
  std::vector<float> depth(max_tile_samples);
  std::vector<int32_t> ids(max_tile_samples);
  std::vector<int32_t> candidates;
  std::vector<TileTest> tests;
  for (const Tile& tile : tiles_) {
    // Candidates in setup order (the order breaks depth ties): quads whose projected bounding
    // box meets the tile's and that do not miss the tile's rays altogether.
    candidates.clear();
    tests.clear();
    double occluder_min_w = 0.0;  // 1 / z below which a quad is behind a covering quad
    double occluder_w_scale = 0.0;
    int32_t occluder = kNoSetup;
    for (size_t q = 0; q < setups.size(); ++q) {
      const QuadSetup& s = setups[q];
      if (!(tile.max_x >= s.lo_x && tile.min_x <= s.hi_x && tile.max_y >= s.lo_y &&
            tile.min_y <= s.hi_y)) {
        continue;
      }
      const TileTest test = TestTile(s.h, s.width_texels, s.height_texels, tile.min_x,
                                     tile.max_x, tile.min_y, tile.max_y);
      if (test.cover == TileCover::kMisses) continue;
      if (test.cover == TileCover::kCovers && test.min_w > occluder_min_w) {
        occluder_min_w = test.min_w;
        occluder_w_scale = test.w_scale;
        occluder = static_cast<int32_t>(q);
      }
      candidates.push_back(static_cast<int32_t>(q));
      tests.push_back(test);
    }
    // A quad nearer nowhere in the tile than the covering quad's farthest point never wins a
    // sub-sample: drop it.
    if (occluder != kNoSetup) {
      size_t kept = 0;
      for (size_t c = 0; c < candidates.size(); ++c) {
        const TileTest& test = tests[c];
        const double margin = kCoverMargin * (test.w_scale + occluder_w_scale);
        if (candidates[c] != occluder && test.max_w < occluder_min_w - margin) continue;
        candidates[kept] = candidates[c];
        tests[kept] = test;
        ++kept;
      }
      candidates.resize(kept);
      tests.resize(kept);
    }
    if (candidates.empty()) {
      for (int y = tile.y0; y < tile.y1; ++y) {
        std::fill(out + static_cast<size_t>(y) * W + tile.x0, out + static_cast<size_t>(y) * W + tile.x1,
                  background);
      }
      continue;
    }
    const int tile_width = tile.x1 - tile.x0;
    if (candidates.size() == 1 && tests[0].cover == TileCover::kCovers) {
      // One quad on every sub-sample: every pixel shades it once at its centre, as below.
      const QuadSetup& setup = setups[candidates[0]];
      size_t tp = tile.pixel_offset;
      for (int y = tile.y0; y < tile.y1; ++y) {
        float* row = out + static_cast<size_t>(y) * W;
        for (int x = tile.x0; x < tile.x1; ++x, ++tp) {
          row[x] = Shade(setup, centre_x_[tp], centre_y_[tp], J_ray_pixel_[tp]);
        }
      }
      continue;
    }
    const int row_samples = tile_width * SS;
    const int tile_samples = row_samples * (tile.y1 - tile.y0);
    SubSampleRays(centre_x_.data() + tile.pixel_offset, centre_y_.data() + tile.pixel_offset,
                  J_ray_pixel_.data() + tile.pixel_offset, tile_samples / SS, sub_offsets_,
                  options_.supersampling, tile_rx.data(), tile_ry.data());
    std::fill(depth.begin(), depth.begin() + tile_samples, 0.0f);
    std::fill(ids.begin(), ids.begin() + tile_samples, kNoSetup);

    // Visibility: every sub-sample of the tile against every candidate quad; nearest wins.
    for (const int32_t q : candidates) {
      Visibility(setups[q], q, tile_rx.data(), tile_ry.data(), tile_samples, depth.data(),
                 ids.data());
    }

    // Shading, multisample style: each quad seen by a pixel is shaded once, at the centroid of
    // the sub-samples it covers (the pixel centre when it covers them all), with the mip level
    // of the pixel's footprint there, and weighted by its share of the sub-samples.
    for (int y = tile.y0; y < tile.y1; ++y) {
      for (int x = tile.x0; x < tile.x1; ++x) {
        const size_t p = static_cast<size_t>(y) * W + x;
        const size_t local = static_cast<size_t>((y - tile.y0) * row_samples + (x - tile.x0) * SS);
        const int32_t* pid = ids.data() + local;
        const size_t tp = tile.pixel_offset + local / SS;
        bool uniform = true;
        for (int k = 1; k < SS; ++k) uniform &= pid[k] == pid[0];
        if (uniform) {
          out[p] = pid[0] == kNoSetup ? background
                                      : Shade(setups[pid[0]], centre_x_[tp], centre_y_[tp],
                                              J_ray_pixel_[tp]);
          continue;
        }
        const float* rx = tile_rx.data() + local;
        const float* ry = tile_ry.data() + local;
        float sum = 0.0f;
        uint64_t done = 0;  // bit k: sub-sample k already accounted for
        for (int k = 0; k < SS; ++k) {
          if (done & (uint64_t{1} << k)) continue;
          const int32_t id = pid[k];
          int n = 0;
          float cx = 0.0f, cy = 0.0f;
          for (int m = k; m < SS; ++m) {
            if (pid[m] != id) continue;
            done |= uint64_t{1} << m;
            ++n;
            cx += rx[m];
            cy += ry[m];
          }
          const float value = id == kNoSetup
                                  ? background
                                  : Shade(setups[id], cx / static_cast<float>(n),
                                          cy / static_cast<float>(n), J_ray_pixel_[tp]);
          sum += static_cast<float>(n) * value;
        }
        out[p] = sum / static_cast<float>(SS);
      }
    }
  }

  const double gain = options_.exposure_gain * exposure_scale;
  if (gain != 1.0) radiance *= gain;
  if (options_.blur_sigma_px > 0.0) {
    cv::GaussianBlur(radiance, radiance, cv::Size(0, 0), options_.blur_sigma_px,
                     options_.blur_sigma_px, cv::BORDER_REPLICATE);
  }

  GrayImage image;
  image.width = W;
  image.height = H;
  image.pixels.resize(pixels);
  uint64_t state = noise_seed;
  const float sigma = static_cast<float>(options_.noise_sigma);
  for (size_t p = 0; p < pixels; ++p) {
    const float noise = sigma > 0.0f ? sigma * normal_quantile_(core::Uniform01(&state)) : 0.0f;
    image.pixels[p] = Quantise(out[p] + noise);
  }
  return image;
}

}  // namespace handeye::vision
