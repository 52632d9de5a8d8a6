#include "handeye/vision/scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>

#include "handeye/core/synthetic.h"

namespace handeye::vision {
namespace {

// Mean of the 2x2 texels below each texel of the next level; at an odd edge the last texel
// is repeated (clamp to edge), so a level covers ceil(n / 2) texels.
MipLevel Downsample(const MipLevel& fine) {
  MipLevel coarse;
  coarse.width = (fine.width + 1) / 2;
  coarse.height = (fine.height + 1) / 2;
  coarse.texels.resize(static_cast<size_t>(coarse.width) * coarse.height);
  for (int y = 0; y < coarse.height; ++y) {
    const int y0 = 2 * y;
    const int y1 = std::min(2 * y + 1, fine.height - 1);
    for (int x = 0; x < coarse.width; ++x) {
      const int x0 = 2 * x;
      const int x1 = std::min(2 * x + 1, fine.width - 1);
      const float* row0 = &fine.texels[static_cast<size_t>(y0) * fine.width];
      const float* row1 = &fine.texels[static_cast<size_t>(y1) * fine.width];
      coarse.texels[static_cast<size_t>(y) * coarse.width + x] =
          0.25f * (row0[x0] + row0[x1] + row1[x0] + row1[x1]);
    }
  }
  return coarse;
}

GrayImage BlankImage(int width, int height, uint8_t value) {
  GrayImage image;
  image.width = width;
  image.height = height;
  image.pixels.assign(static_cast<size_t>(width) * height, value);
  return image;
}

void FillRect(GrayImage* image, int x0, int y0, int x1, int y1, uint8_t value) {
  x0 = std::max(x0, 0);
  y0 = std::max(y0, 0);
  x1 = std::min(x1, image->width);
  y1 = std::min(y1, image->height);
  for (int y = y0; y < y1; ++y) {
    std::fill(image->pixels.begin() + static_cast<ptrdiff_t>(y) * image->width + x0,
              image->pixels.begin() + static_cast<ptrdiff_t>(y) * image->width + x1, value);
  }
}

void FillDisc(GrayImage* image, double cx, double cy, double r, uint8_t value) {
  const int y0 = std::max(0, static_cast<int>(std::floor(cy - r)));
  const int y1 = std::min(image->height - 1, static_cast<int>(std::ceil(cy + r)));
  const int x0 = std::max(0, static_cast<int>(std::floor(cx - r)));
  const int x1 = std::min(image->width - 1, static_cast<int>(std::ceil(cx + r)));
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
      if (dx * dx + dy * dy <= r * r) image->pixels[static_cast<size_t>(y) * image->width + x] = value;
    }
  }
}

Eigen::Isometry3d Translation(double x, double y) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, 0.0);
  return T;
}

}  // namespace

Texture MakeTexture(GrayImage image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height) {
    throw std::invalid_argument("MakeTexture: image " + std::to_string(image.width) + " x " +
                                std::to_string(image.height) + " with " +
                                std::to_string(image.pixels.size()) + " pixels");
  }
  Texture texture;
  MipLevel base;
  base.width = image.width;
  base.height = image.height;
  base.texels.assign(image.pixels.begin(), image.pixels.end());
  texture.mips.push_back(std::move(base));
  while (texture.mips.back().width > 1 || texture.mips.back().height > 1) {
    texture.mips.push_back(Downsample(texture.mips.back()));
  }
  texture.image = std::move(image);
  return texture;
}

void Scene::AddBox(const Eigen::Isometry3d& T_ref_box, const Eigen::Vector3d& size_m,
                   std::shared_ptr<const Texture> texture) {
  const Eigen::Vector3d half = 0.5 * size_m;
  for (int k = 0; k < 3; ++k) {
    const int ka = (k + 1) % 3;
    const int kb = (k + 2) % 3;
    for (const double sign : {1.0, -1.0}) {
      // Face axes a, b with a x b = -n: the face frame's -z side is outside the box.
      const Eigen::Vector3d n = sign * Eigen::Vector3d::Unit(k);
      const Eigen::Vector3d a = Eigen::Vector3d::Unit(ka);
      const Eigen::Vector3d b = -sign * Eigen::Vector3d::Unit(kb);
      Eigen::Isometry3d T_box_face = Eigen::Isometry3d::Identity();
      T_box_face.linear().col(0) = a;
      T_box_face.linear().col(1) = b;
      T_box_face.linear().col(2) = a.cross(b);
      T_box_face.translation() = n * half[k] - a * half[ka] - b * half[kb];
      quads.push_back(TexturedQuad{T_ref_box * T_box_face, size_m[ka], size_m[kb], texture, false});
    }
  }
}

std::vector<Eigen::Vector3d> ChessboardTarget::InnerCorners() const {
  std::vector<Eigen::Vector3d> corners;
  corners.reserve(static_cast<size_t>(inner_cols) * inner_rows);
  for (int j = 0; j < inner_rows; ++j) {
    for (int i = 0; i < inner_cols; ++i) corners.emplace_back(i * square_m, j * square_m, 0.0);
  }
  return corners;
}

TexturedQuad ChessboardTarget::Quad(std::shared_ptr<const Texture> texture) const {
  const double offset = (1.0 + margin_squares) * square_m;
  return TexturedQuad{Translation(-offset, -offset), TotalSquaresX() * square_m,
                      TotalSquaresY() * square_m, std::move(texture)};
}

Texture MakeChessboardTexture(const ChessboardTarget& target, int pixels_per_square) {
  target.Validate();
  if (pixels_per_square < 1) {
    throw std::invalid_argument("MakeChessboardTexture: pixels_per_square " +
                                std::to_string(pixels_per_square) + " < 1");
  }
  const double margin_texels = target.margin_squares * pixels_per_square;
  const int margin = static_cast<int>(std::lround(margin_texels));
  if (std::abs(margin_texels - margin) > 1e-9) {
    throw std::invalid_argument("MakeChessboardTexture: margin_squares " +
                                std::to_string(target.margin_squares) + " x pixels_per_square " +
                                std::to_string(pixels_per_square) +
                                " is not a whole number of texels");
  }
  const int squares_x = target.inner_cols + 1;
  const int squares_y = target.inner_rows + 1;
  GrayImage image = BlankImage(squares_x * pixels_per_square + 2 * margin,
                               squares_y * pixels_per_square + 2 * margin, 255);
  for (int j = 0; j < squares_y; ++j) {
    for (int i = 0; i < squares_x; ++i) {
      if ((i + j) % 2 != 0) continue;
      const int x0 = margin + i * pixels_per_square;
      const int y0 = margin + j * pixels_per_square;
      FillRect(&image, x0, y0, x0 + pixels_per_square, y0 + pixels_per_square, 0);
    }
  }
  return MakeTexture(std::move(image));
}

std::array<Eigen::Vector3d, 4> AprilTagTarget::Corners() const {
  const double h = 0.5 * size_m;
  return {Eigen::Vector3d(-h, -h, 0.0), Eigen::Vector3d(h, -h, 0.0), Eigen::Vector3d(h, h, 0.0),
          Eigen::Vector3d(-h, h, 0.0)};
}

TexturedQuad AprilTagTarget::Quad(std::shared_ptr<const Texture> texture) const {
  const double total =
      size_m * (kAprilTagBlackBits + 2.0 * kAprilTagWhiteBorderBits) / kAprilTagBlackBits;
  return TexturedQuad{Translation(-0.5 * total, -0.5 * total), total, total, std::move(texture)};
}

Texture MakeAprilTagTexture(int tag_id, int pixels_per_bit) {
  const cv::Ptr<cv::aruco::Dictionary> dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  const int tags = dictionary->bytesList.rows;
  if (tag_id < 0 || tag_id >= tags) {
    throw std::invalid_argument("MakeAprilTagTexture: tag_id " + std::to_string(tag_id) +
                                " outside tag36h11 [0, " + std::to_string(tags) + ")");
  }
  if (pixels_per_bit < 1) {
    throw std::invalid_argument("MakeAprilTagTexture: pixels_per_bit " +
                                std::to_string(pixels_per_bit) + " < 1");
  }
  cv::Mat marker;
  dictionary->drawMarker(tag_id, kAprilTagBlackBits * pixels_per_bit, marker, 1);
  const int border = kAprilTagWhiteBorderBits * pixels_per_bit;
  const int side = marker.cols + 2 * border;
  GrayImage image = BlankImage(side, side, 255);
  for (int y = 0; y < marker.rows; ++y) {
    const uint8_t* row = marker.ptr<uint8_t>(y);
    std::copy(row, row + marker.cols,
              image.pixels.begin() + static_cast<ptrdiff_t>(y + border) * side + border);
  }
  return MakeTexture(std::move(image));
}

std::array<double, 4> AprilTagBoard::Extent() const {
  std::array<double, 4> e = {std::numeric_limits<double>::infinity(),
                             std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity()};
  for (const AprilTagBoardTag& tag : tags) {
    const detail::BoardSquare s = detail::SquareOf(tag, kAprilTagWhiteBorderBits);
    for (const double a : {-1.0, 1.0}) {
      for (const double b : {-1.0, 1.0}) {
        const Eigen::Vector2d p = s.centre + s.half * (a * s.ax + b * s.ay);
        e[0] = std::min(e[0], p.x());
        e[1] = std::min(e[1], p.y());
        e[2] = std::max(e[2], p.x());
        e[3] = std::max(e[3], p.y());
      }
    }
  }
  return {e[0] - margin_m, e[1] - margin_m, e[2] + margin_m, e[3] + margin_m};
}

TexturedQuad AprilTagBoard::Quad(std::shared_ptr<const Texture> texture) const {
  const std::array<double, 4> e = Extent();
  return TexturedQuad{Translation(e[0], e[1]), e[2] - e[0], e[3] - e[1], std::move(texture)};
}

Texture MakeAprilTagBoardTexture(const AprilTagBoard& board, int texels_per_bit) {
  board.Validate();
  if (texels_per_bit < 1) {
    throw std::invalid_argument("MakeAprilTagBoardTexture: texels_per_bit " +
                                std::to_string(texels_per_bit) + " < 1");
  }
  double min_size = board.tags.front().size_m;
  for (const AprilTagBoardTag& tag : board.tags) min_size = std::min(min_size, tag.size_m);
  const double nominal_m = min_size / kAprilTagBlackBits / texels_per_bit;
  const std::array<double, 4> e = board.Extent();
  const double wx = std::ceil((e[2] - e[0]) / nominal_m - 1e-9);
  const double wy = std::ceil((e[3] - e[1]) / nominal_m - 1e-9);
  constexpr int kMaxSide = 8192;
  if (wx > kMaxSide || wy > kMaxSide) {
    throw std::invalid_argument("MakeAprilTagBoardTexture: " + std::to_string(wx) + " x " +
                                std::to_string(wy) + " texels, above " +
                                std::to_string(kMaxSide) + " a side");
  }
  const int width = static_cast<int>(wx), height = static_cast<int>(wy);
  // Texels span the extent exactly (a hair below the nominal size).
  const double texel_x = (e[2] - e[0]) / width, texel_y = (e[3] - e[1]) / height;
  GrayImage image = BlankImage(width, height, 255);
  const cv::Ptr<cv::aruco::Dictionary> dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  constexpr int kSub = 4;  // samples per texel and axis
  for (const AprilTagBoardTag& tag : board.tags) {
    cv::Mat bits;  // one pixel per bit, 0 or 255
    dictionary->drawMarker(tag.id, kAprilTagBlackBits, bits, 1);
    const detail::BoardSquare s = detail::SquareOf(tag, 0);
    const double reach = s.half * std::sqrt(2.0);
    const int u0 = std::max(0, static_cast<int>(std::floor((s.centre.x() - reach - e[0]) / texel_x)));
    const int u1 = std::min(width, static_cast<int>(std::ceil((s.centre.x() + reach - e[0]) / texel_x)));
    const int v0 = std::max(0, static_cast<int>(std::floor((s.centre.y() - reach - e[1]) / texel_y)));
    const int v1 = std::min(height, static_cast<int>(std::ceil((s.centre.y() + reach - e[1]) / texel_y)));
    const double bit_m = tag.size_m / kAprilTagBlackBits;
    for (int v = v0; v < v1; ++v) {
      for (int u = u0; u < u1; ++u) {
        double sum = 0.0;
        bool touched = false;
        for (int j = 0; j < kSub; ++j) {
          for (int i = 0; i < kSub; ++i) {
            const Eigen::Vector2d p(e[0] + (u + (i + 0.5) / kSub) * texel_x,
                                    e[1] + (v + (j + 0.5) / kSub) * texel_y);
            const Eigen::Vector2d d = p - s.centre;
            // Bit coordinates: 0 .. 8 across the black square, from its top-left corner.
            const double bx = (d.dot(s.ax) + s.half) / bit_m;
            const double by = (d.dot(s.ay) + s.half) / bit_m;
            if (bx >= 0.0 && by >= 0.0 && bx < kAprilTagBlackBits && by < kAprilTagBlackBits) {
              sum += bits.at<uint8_t>(static_cast<int>(by), static_cast<int>(bx));
              touched = true;
            } else {
              sum += 255.0;
            }
          }
        }
        if (touched) {
          image.pixels[static_cast<size_t>(v) * width + u] =
              static_cast<uint8_t>(std::lround(sum / (kSub * kSub)));
        }
      }
    }
  }
  return MakeTexture(std::move(image));
}

Texture MakeRandomTexture(int width, int height, uint64_t seed) {
  if (width < 8 || height < 8) {
    throw std::invalid_argument("MakeRandomTexture: size " + std::to_string(width) + " x " +
                                std::to_string(height) + " below 8 x 8");
  }
  uint64_t state = seed;
  auto grey = [&state] { return static_cast<uint8_t>(core::Uniform01(&state) * 255.999); };
  GrayImage image = BlankImage(width, height, grey());
  // Shapes from a third of the texture down to 4 texels; at each scale about one shape per
  // (scale x scale) area, so every scale holds edges and corners.
  for (double scale = std::max(width, height) / 3.0; scale >= 4.0; scale *= 0.5) {
    const int count = std::max(4, static_cast<int>(0.5 * width * height / (scale * scale)));
    for (int k = 0; k < count; ++k) {
      const double cx = core::Uniform01(&state) * width;
      const double cy = core::Uniform01(&state) * height;
      const double sx = scale * (0.5 + 0.5 * core::Uniform01(&state));
      const double sy = scale * (0.5 + 0.5 * core::Uniform01(&state));
      const uint8_t value = grey();
      if (core::Uniform01(&state) < 0.7) {
        FillRect(&image, static_cast<int>(cx - 0.5 * sx), static_cast<int>(cy - 0.5 * sy),
                 static_cast<int>(cx + 0.5 * sx), static_cast<int>(cy + 0.5 * sy), value);
      } else {
        FillDisc(&image, cx, cy, 0.5 * sx, value);
      }
    }
  }
  return MakeTexture(std::move(image));
}

}  // namespace handeye::vision
