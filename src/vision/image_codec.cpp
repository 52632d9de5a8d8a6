#include "handeye/vision/image_codec.h"

#include <algorithm>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace handeye::vision {
namespace {

// Larger images than this are refused before any size arithmetic can overflow.
constexpr int32_t kMaxSide = 1 << 15;

int Channels(PixelFormat format) {
  switch (format) {
    case PixelFormat::kGray:
      return 1;
    case PixelFormat::kRgb:
    case PixelFormat::kBgr:
      return 3;
    case PixelFormat::kMjpeg:
      return 0;
  }
  return -1;
}

std::string FormatName(PixelFormat format) {
  const int32_t code = static_cast<int32_t>(format);
  std::string fourcc;
  for (int k = 0; k < 4; ++k) {
    const char c = static_cast<char>((code >> (8 * k)) & 0xFF);
    fourcc += (c >= 32 && c < 127) ? c : '?';
  }
  return std::to_string(code) + " ('" + fourcc + "')";
}

}  // namespace

EncodedImage Encode(const GrayImage& image, PixelFormat format, int64_t utime, int jpeg_quality) {
  if (image.width <= 0 || image.height <= 0 || image.width > kMaxSide || image.height > kMaxSide ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height) {
    throw std::invalid_argument("Encode: image " + std::to_string(image.width) + " x " +
                                std::to_string(image.height) + " with " +
                                std::to_string(image.pixels.size()) + " pixels");
  }
  if (jpeg_quality < 1 || jpeg_quality > 100) {
    throw std::invalid_argument("Encode: jpeg_quality " + std::to_string(jpeg_quality) +
                                " outside 1..100");
  }
  EncodedImage encoded;
  encoded.utime = utime;
  encoded.width = image.width;
  encoded.height = image.height;
  encoded.format = format;
  switch (format) {
    case PixelFormat::kGray:
      encoded.row_stride = image.width;
      encoded.data = image.pixels;
      return encoded;
    case PixelFormat::kRgb:
    case PixelFormat::kBgr:
      encoded.row_stride = 3 * image.width;
      encoded.data.resize(3 * image.pixels.size());
      for (size_t k = 0; k < image.pixels.size(); ++k) {
        std::fill_n(encoded.data.begin() + static_cast<ptrdiff_t>(3 * k), 3, image.pixels[k]);
      }
      return encoded;
    case PixelFormat::kMjpeg: {
      const cv::Mat grey(image.height, image.width, CV_8UC1,
                         const_cast<uint8_t*>(image.pixels.data()));
      encoded.row_stride = 0;
      if (!cv::imencode(".jpg", grey, encoded.data, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality})) {
        throw std::runtime_error("Encode: OpenCV's JPEG encoder failed");
      }
      return encoded;
    }
  }
  throw std::invalid_argument("Encode: unknown pixel format " + FormatName(format));
}

GrayImage Decode(const EncodedImage& encoded) {
  const std::string where = "Decode (utime " + std::to_string(encoded.utime) + "): ";
  const int channels = Channels(encoded.format);
  if (channels < 0) {
    throw ImageDecodeError(where + "unsupported pixel format " + FormatName(encoded.format));
  }
  if (encoded.width <= 0 || encoded.width > kMaxSide) {
    throw ImageDecodeError(where + "width " + std::to_string(encoded.width) + " outside 1.." +
                           std::to_string(kMaxSide));
  }
  if (encoded.height <= 0 || encoded.height > kMaxSide) {
    throw ImageDecodeError(where + "height " + std::to_string(encoded.height) + " outside 1.." +
                           std::to_string(kMaxSide));
  }
  GrayImage image;
  image.width = encoded.width;
  image.height = encoded.height;
  if (channels == 0) {
    if (encoded.data.empty()) throw ImageDecodeError(where + "empty JPEG data (size 0)");
    cv::Mat grey;
    try {
      grey = cv::imdecode(encoded.data, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      grey.release();
    }
    if (grey.empty()) {
      throw ImageDecodeError(where + "corrupt JPEG (" + std::to_string(encoded.data.size()) +
                             " bytes)");
    }
    if (grey.cols != encoded.width || grey.rows != encoded.height) {
      throw ImageDecodeError(where + "JPEG is " + std::to_string(grey.cols) + " x " +
                             std::to_string(grey.rows) + " but width x height say " +
                             std::to_string(encoded.width) + " x " +
                             std::to_string(encoded.height));
    }
    image.pixels.resize(static_cast<size_t>(image.width) * image.height);
    for (int y = 0; y < grey.rows; ++y) {
      std::copy_n(grey.ptr<uint8_t>(y), grey.cols,
                  image.pixels.begin() + static_cast<ptrdiff_t>(y) * image.width);
    }
    return image;
  }
  const int64_t row_bytes = static_cast<int64_t>(encoded.width) * channels;
  if (encoded.row_stride < row_bytes) {
    throw ImageDecodeError(where + "row_stride " + std::to_string(encoded.row_stride) +
                           " smaller than width x channels = " + std::to_string(row_bytes));
  }
  const int64_t expected = static_cast<int64_t>(encoded.row_stride) * encoded.height;
  if (static_cast<int64_t>(encoded.data.size()) != expected) {
    throw ImageDecodeError(where + "data size " + std::to_string(encoded.data.size()) +
                           " differs from height x row_stride = " + std::to_string(expected));
  }
  const cv::Mat raw(encoded.height, encoded.width, channels == 1 ? CV_8UC1 : CV_8UC3,
                    const_cast<uint8_t*>(encoded.data.data()),
                    static_cast<size_t>(encoded.row_stride));
  image.pixels.resize(static_cast<size_t>(image.width) * image.height);
  cv::Mat grey(encoded.height, encoded.width, CV_8UC1, image.pixels.data());
  if (channels == 1) {
    raw.copyTo(grey);
  } else {
    cv::cvtColor(raw, grey,
                 encoded.format == PixelFormat::kRgb ? cv::COLOR_RGB2GRAY : cv::COLOR_BGR2GRAY);
  }
  return image;
}

}  // namespace handeye::vision
