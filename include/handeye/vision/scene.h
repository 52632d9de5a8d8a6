#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "handeye/vision/image.h"

namespace handeye::vision {

/// One level of a texture's mip pyramid: level L has texels of 2^L x 2^L base texels, each the
/// mean of the four texels below it (clamped at odd edges), in grey levels 0..255.
struct MipLevel {
  int width = 0;
  int height = 0;
  std::vector<float> texels;  ///< row-major, texels[y * width + x]
};

/// Texture on a planar rectangle: texel (u, v) covers [u, u+1) x [v, v+1) and maps linearly to
/// the rectangle [0, size_x_m] x [0, size_y_m] of the quad's own frame (z = 0 plane).
struct Texture {
  GrayImage image;
  /// mips[0] is `image` as floats; empty means the renderer builds them on every Render.
  std::vector<MipLevel> mips;
};

/// A texture with its mip pyramid built. Throws std::invalid_argument on an empty image or a
/// pixel count that does not match width x height.
Texture MakeTexture(GrayImage image);

/// A planar textured rectangle. Its own frame `quad`: the texture's u along +x, v along +y, on
/// the z = 0 plane; seen from the -z side the texture appears as in its image (the OpenCV
/// convention of the target frames).
struct TexturedQuad {
  Eigen::Isometry3d T_ref_quad = Eigen::Isometry3d::Identity();
  double size_x_m = 0.0;  ///< metres along x, covered by the texture's width
  double size_y_m = 0.0;  ///< metres along y, covered by the texture's height
  std::shared_ptr<const Texture> texture;
  /// Rendered from both sides (the back shows the texture mirrored); false: only from the
  /// front (-z) side, as for the faces of a closed box, whose backs are hidden anyway.
  bool two_sided = true;
};

/// The world to render: quads in the frame `ref`, and a uniform background (grey level) where
/// no quad is hit.
struct Scene {
  std::vector<TexturedQuad> quads;
  uint8_t background = 128;

  /// Adds the six faces of a box centred at the origin of T_ref_box with side lengths size_m
  /// (metres, along the box's x, y, z); each face shows `texture` unmirrored from outside and
  /// is one-sided (two_sided = false).
  void AddBox(const Eigen::Isometry3d& T_ref_box, const Eigen::Vector3d& size_m,
              std::shared_ptr<const Texture> texture);
};

/// Chessboard geometry: inner_cols x inner_rows inner corners, square_m side. The target frame
/// `ref`: origin at the first inner corner, x along a row, y down the columns, z into the board
/// (OpenCV's convention), so that InnerCorners() lists corners in the order
/// cv::findChessboardCorners reports for an unrotated view. The square beyond corner 0
/// (at x, y < 0) is black; a white margin of margin_squares surrounds the squares.
struct ChessboardTarget {
  int inner_cols = 9;
  int inner_rows = 6;
  double square_m = 0.03;        ///< metres
  double margin_squares = 1.0;   ///< white margin on every side, in squares

  /// Throws std::invalid_argument naming the field: fewer than 2 corners along an axis,
  /// non-positive sizes, or a symmetric board (inner_cols + inner_rows even: its 180 degree
  /// rotation looks the same, so corner 0 would be ambiguous).
  void Validate() const;
  /// Corner (i, j) at index j * inner_cols + i is (i, j, 0) * square_m, metres in `ref`.
  std::vector<Eigen::Vector3d> InnerCorners() const;
  /// Squares along x and y including the margins.
  double TotalSquaresX() const { return inner_cols + 1 + 2.0 * margin_squares; }
  double TotalSquaresY() const { return inner_rows + 1 + 2.0 * margin_squares; }
  /// The quad of a texture from MakeChessboardTexture(*this, ...), T_ref_quad placed so that
  /// the texture's corners land on InnerCorners().
  TexturedQuad Quad(std::shared_ptr<const Texture> texture) const;
};

// Inline: io validates the targets of a scenario with the vision data types alone.
inline void ChessboardTarget::Validate() const {
  std::string problems;
  if (inner_cols < 2) problems += " inner_cols " + std::to_string(inner_cols) + " < 2;";
  if (inner_rows < 2) problems += " inner_rows " + std::to_string(inner_rows) + " < 2;";
  if (!(square_m > 0.0) || !std::isfinite(square_m)) {
    problems += " square_m " + std::to_string(square_m) + " must be positive;";
  }
  if (!(margin_squares >= 0.0) || !std::isfinite(margin_squares)) {
    problems += " margin_squares " + std::to_string(margin_squares) + " must be >= 0;";
  }
  if ((inner_cols + inner_rows) % 2 == 0) {
    problems += " inner corners " + std::to_string(inner_cols) + " x " +
                std::to_string(inner_rows) +
                " make a symmetric board (square counts both odd or both even): corner 0 is "
                "ambiguous under a 180 degree rotation;";
  }
  if (!problems.empty()) throw std::invalid_argument("ChessboardTarget:" + problems);
}

/// Square (i, j) of the (inner_cols + 1) x (inner_rows + 1) squares is black when i + j is
/// even; `pixels_per_square` texels per square. Throws std::invalid_argument for an invalid
/// target or when margin_squares * pixels_per_square is not a whole number of texels.
Texture MakeChessboardTexture(const ChessboardTarget& target, int pixels_per_square);

/// White bits around the black border of a rendered AprilTag (the tag's quiet zone).
constexpr int kAprilTagWhiteBorderBits = 2;
/// Bits across the black square of a tag36h11: 6 data bits and a 1-bit black border each side.
constexpr int kAprilTagBlackBits = 8;

/// An AprilTag 36h11 target. Frame `ref`: origin at the tag centre, x right, y down, z into the
/// tag (as seen in the texture image).
struct AprilTagTarget {
  int id = 0;
  double size_m = 0.1;  ///< side of the black square, metres

  /// Corners of the black square, metres in `ref`, in cv::aruco's order: top-left, top-right,
  /// bottom-right, bottom-left of the texture image.
  std::array<Eigen::Vector3d, 4> Corners() const;
  /// The quad of a texture from MakeAprilTagTexture(id, ...), white border included.
  TexturedQuad Quad(std::shared_ptr<const Texture> texture) const;
};

/// Tag `tag_id` of tag36h11 (cv::aruco DICT_APRILTAG_36h11) with kAprilTagWhiteBorderBits of
/// white border, pixels_per_bit texels per bit. Throws std::invalid_argument for an id outside
/// the dictionary or pixels_per_bit < 1.
Texture MakeAprilTagTexture(int tag_id, int pixels_per_bit);

/// Tags in tag36h11: ids 0 .. kAprilTag36h11Tags - 1.
constexpr int kAprilTag36h11Tags = 587;

/// AprilTag families an AprilTagBoard may use: tag36h11 only (the family cv::aruco draws and
/// ViSP decodes alike, and the one AprilTag recommends).
enum class AprilTagFamily { kTag36h11 };

/// One tag of an AprilTagBoard: the pose of its centre (its AprilTagTarget frame) in the board.
struct AprilTagBoardTag {
  int id = 0;
  double size_m = 0.05;  ///< side of the black square, metres
  Eigen::Isometry3d T_board_tag = Eigen::Isometry3d::Identity();

  /// Corners of the black square in the board frame, in AprilTagTarget::Corners() order.
  std::array<Eigen::Vector3d, 4> BoardCorners() const {
    const std::array<Eigen::Vector3d, 4> c = AprilTagTarget{id, size_m}.Corners();
    return {T_board_tag * c[0], T_board_tag * c[1], T_board_tag * c[2], T_board_tag * c[3]};
  }
};

/// A planar board of AprilTags on white. Frame `board` (the target frame ref): the tags' poses
/// are given in it; the board is its z = 0 plane, seen from its -z side like every target
/// (x right, y down as the camera sees its front). The white board covers the tags' white
/// borders (kAprilTagWhiteBorderBits) plus margin_m on every side.
struct AprilTagBoard {
  AprilTagFamily family = AprilTagFamily::kTag36h11;
  std::vector<AprilTagBoardTag> tags;
  double margin_m = 0.01;  ///< white beyond the outermost tags' white borders, metres

  /// Throws std::invalid_argument listing every problem: no tags, an id outside the family
  /// or repeated, a non-positive size, a tag off the board plane (z != 0 or its z axis not the
  /// board's), a tag's black square inside another tag's white border, a negative margin.
  void Validate() const;
  /// The board's rectangle in its frame: [min_x, min_y, max_x, max_y], metres.
  std::array<double, 4> Extent() const;
  /// The quad of a texture from MakeAprilTagBoardTexture(*this, ...); the texture's texels
  /// span Extent() exactly.
  TexturedQuad Quad(std::shared_ptr<const Texture> texture) const;
};

namespace detail {
// The square of `tag` (its black square grown by border_bits on every side) as its centre,
// two unit axes and half side, in the board plane.
struct BoardSquare {
  Eigen::Vector2d centre, ax, ay;
  double half = 0.0;
};
inline BoardSquare SquareOf(const AprilTagBoardTag& tag, int border_bits) {
  const double half = 0.5 * tag.size_m * (kAprilTagBlackBits + 2.0 * border_bits) /
                      kAprilTagBlackBits;
  return {tag.T_board_tag.translation().head<2>(), tag.T_board_tag.linear().col(0).head<2>(),
          tag.T_board_tag.linear().col(1).head<2>(), half};
}
// Whether two squares overlap (separating axis test; touching is not overlapping).
inline bool SquaresOverlap(const BoardSquare& a, const BoardSquare& b) {
  const Eigen::Vector2d d = b.centre - a.centre;
  for (const Eigen::Vector2d& axis : {a.ax, a.ay, b.ax, b.ay}) {
    const double ra = a.half * (std::abs(a.ax.dot(axis)) + std::abs(a.ay.dot(axis)));
    const double rb = b.half * (std::abs(b.ax.dot(axis)) + std::abs(b.ay.dot(axis)));
    if (std::abs(d.dot(axis)) >= ra + rb - 1e-12) return false;
  }
  return true;
}
}  // namespace detail

// Inline: io validates the boards of a scenario with the vision data types alone.
inline void AprilTagBoard::Validate() const {
  std::string problems;
  if (tags.empty()) problems += " no tags;";
  if (!(margin_m >= 0.0) || !std::isfinite(margin_m)) {
    problems += " margin_m " + std::to_string(margin_m) + " must be >= 0;";
  }
  bool geometry_ok = true;
  for (size_t i = 0; i < tags.size(); ++i) {
    const AprilTagBoardTag& t = tags[i];
    const std::string name = " tags[" + std::to_string(i) + "] (id " + std::to_string(t.id) + ")";
    if (t.id < 0 || t.id >= kAprilTag36h11Tags) {
      problems += name + ": id outside tag36h11 [0, " + std::to_string(kAprilTag36h11Tags) + ");";
    }
    for (size_t j = 0; j < i; ++j) {
      if (tags[j].id == t.id) problems += name + ": id repeats tags[" + std::to_string(j) + "];";
    }
    if (!(t.size_m > 0.0) || !std::isfinite(t.size_m)) {
      problems += name + ": size_m " + std::to_string(t.size_m) + " must be positive;";
      geometry_ok = false;
    }
    if (!t.T_board_tag.matrix().allFinite() ||
        std::abs(t.T_board_tag.translation().z()) > 1e-9 ||
        (t.T_board_tag.linear().col(2) - Eigen::Vector3d::UnitZ()).norm() > 1e-9) {
      problems += name + ": off the board plane (z must be 0 and the tag turned about z only);";
      geometry_ok = false;
    }
  }
  // A tag's black square must stay out of every other tag's white border (its quiet zone).
  for (size_t i = 0; geometry_ok && i < tags.size(); ++i) {
    for (size_t j = 0; j < tags.size(); ++j) {
      if (i != j && detail::SquaresOverlap(detail::SquareOf(tags[i], 0),
                                           detail::SquareOf(tags[j], kAprilTagWhiteBorderBits))) {
        problems += " tags[" + std::to_string(i) + "]'s black square overlaps tags[" +
                    std::to_string(j) + "] with its white border;";
      }
    }
  }
  if (!problems.empty()) throw std::invalid_argument("AprilTagBoard:" + problems);
}

/// The board's white rectangle with every tag drawn into it (tag36h11 bit patterns from
/// cv::aruco), texels_per_bit texels across a bit of the smallest tag; each texel is the
/// area average of 4 x 4 samples, so tags off the texel grid or turned keep their geometry.
/// Throws std::invalid_argument for an invalid board, texels_per_bit < 1, or a texture above
/// 8192 texels a side.
Texture MakeAprilTagBoardTexture(const AprilTagBoard& board, int texels_per_bit);

/// Multi-scale random texture for KLT: layers of rectangles and discs of random grey levels
/// from large to small, so that it has strong corners at every scale. Deterministic in `seed`.
/// Throws std::invalid_argument for a size below 8 x 8.
Texture MakeRandomTexture(int width, int height, uint64_t seed);

}  // namespace handeye::vision
