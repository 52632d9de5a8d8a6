#pragma once

#include <cstdint>
#include <vector>

namespace handeye::vision {

/// Pixel formats as the FourCC codes of bot_core image_t (little-endian ASCII), so that
/// existing drivers and logs interoperate.
enum class PixelFormat : int32_t {
  kGray = 1497715271,   ///< "GREY": 8-bit grey
  kRgb = 859981650,     ///< "RGB3": 8-bit R, G, B
  kBgr = 861030210,     ///< "BGR3": 8-bit B, G, R
  kMjpeg = 1196444237,  ///< "MJPG": one JPEG image
};

/// An 8-bit grey image, row-major without padding: pixel (x, y) is pixels[y * width + x].
/// The pixel centre of (x, y) is at image coordinates (x, y), as in OpenCV.
struct GrayImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;
};

/// An image as it travels on the bus (the fields of bot_core image_t without metadata):
/// data holds height rows of row_stride bytes for raw formats, or the compressed stream.
struct EncodedImage {
  int64_t utime = 0;  ///< microseconds, camera clock (exposure midpoint)
  int32_t width = 0;
  int32_t height = 0;
  int32_t row_stride = 0;  ///< bytes per row; 0 for compressed formats
  PixelFormat format = PixelFormat::kGray;
  std::vector<uint8_t> data;
};

}  // namespace handeye::vision
