#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

#include "handeye/core/error.h"
#include "handeye/vision/image.h"

namespace handeye::vision {

/// A malformed EncodedImage: the message names the field and value (width, height, row_stride,
/// data size, pixel format) or says the JPEG stream is corrupt; kind() is
/// ErrorKind::kImageDecode.
class ImageDecodeError : public Error {
 public:
  explicit ImageDecodeError(const std::string& message) : Error(ErrorKind::kImageDecode, message) {}
};

/// Encodes a grey image for the bus: kGray as is (row_stride = width), kRgb / kBgr with the grey
/// value in all three channels (row_stride = 3 width), kMjpeg as a greyscale JPEG of
/// jpeg_quality (1..100, row_stride 0). utime in microseconds. Throws std::invalid_argument for
/// an inconsistent image, an unknown format or a quality outside 1..100.
EncodedImage Encode(const GrayImage& image, PixelFormat format, int64_t utime,
                    int jpeg_quality = 90);

/// Decodes to grey (RGB / BGR with OpenCV's weights 0.299 R + 0.587 G + 0.114 B). Every size
/// check is made before the data is touched. Throws ImageDecodeError for: width or height not
/// positive or too large, row_stride smaller than a row, data size not height x row_stride, an
/// unknown pixel format, an empty or corrupt JPEG, a JPEG whose size differs from
/// width x height, or a CMYK or YCCK JPEG (unsupported; MJPEG cameras send YCbCr or grey).
GrayImage Decode(const EncodedImage& encoded);

}  // namespace handeye::vision
