#include "handeye/vision/image_codec.h"

#include <algorithm>
#include <csetjmp>
#include <cstdio>
#include <new>
#include <vector>

#include <jpeglib.h>
#include <jerror.h>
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

// Bytes between the last block and the end-of-image marker that are padding, not lost data.
constexpr int kMaxPaddingBytes = 8;

// libjpeg reports an error by calling error_exit, which must not return: OnJpegError longjmps
// back to DecodeJpeg with the message. Corrupt entropy data is only a warning to libjpeg (it
// fills the rest of the image with grey and carries on); the warnings that mean pixels were lost
// are errors here, and so are extraneous bytes before any marker but the end of image, or more
// than kMaxPaddingBytes of them (a burst of bad bytes can throw the Huffman decoder out of step
// so that it ends the scan early: the rest of the data is then "extraneous"). The others leave
// the image whole: a few bytes of padding before the end of image (some UVC cameras send them
// on every frame), zero Ss/Se/Ah/Al in a baseline scan header (some cameras write that in every
// frame; libjpeg ignores the fields), an unknown JFIF revision, a bad ICC profile.
struct JpegErrors {
  jpeg_error_mgr manager;  // first: libjpeg hands back a pointer to it
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

[[noreturn]] void OnJpegError(j_common_ptr info) {
  auto* errors = reinterpret_cast<JpegErrors*>(info->err);
  info->err->format_message(info, errors->message);
  std::longjmp(errors->jump, 1);
}

void OnJpegMessage(j_common_ptr info, int level) {
  if (level >= 0) return;  // trace messages
  switch (info->err->msg_code) {
    case JWRN_ARITH_BAD_CODE:
    case JWRN_BOGUS_PROGRESSION:
    case JWRN_HIT_MARKER:
    case JWRN_HUFF_BAD_CODE:
    case JWRN_JPEG_EOF:
    case JWRN_MUST_RESYNC:
      OnJpegError(info);
    case JWRN_EXTRANEOUS_DATA:
      if (info->err->msg_parm.i[1] != 0xD9 || info->err->msg_parm.i[0] > kMaxPaddingBytes) OnJpegError(info);
      return;
    default:
      return;
  }
}

// Decodes the JPEG in data[0..size) to grey (the luma of a colour JPEG) into *pixels, sized to
// width x height once the header agrees with them. Returns an empty string, or what is wrong:
// libjpeg's message, the JPEG's size when it is not width x height (found from the header,
// before anything is allocated), or an allocation that failed. Only trivially destructible
// objects live here, so the longjmp skips no destructor.
std::string DecodeJpeg(const uint8_t* data, size_t size, int32_t width, int32_t height,
                       std::vector<uint8_t>* pixels) {
  jpeg_decompress_struct info;
  JpegErrors errors;
  info.err = jpeg_std_error(&errors.manager);
  errors.manager.error_exit = OnJpegError;
  errors.manager.emit_message = OnJpegMessage;
  char problem[JMSG_LENGTH_MAX + 64] = "";
  if (setjmp(errors.jump) == 0) {
    jpeg_create_decompress(&info);
    jpeg_mem_src(&info, data, static_cast<unsigned long>(size));
    jpeg_read_header(&info, TRUE);
    if (info.image_width != static_cast<JDIMENSION>(width) ||
        info.image_height != static_cast<JDIMENSION>(height)) {
      std::snprintf(problem, sizeof problem, "JPEG is %u x %u but width x height say %d x %d",
                    info.image_width, info.image_height, width, height);
    } else if (info.jpeg_color_space == JCS_CMYK || info.jpeg_color_space == JCS_YCCK) {
      // libjpeg converts these to CMYK only; no camera sends them. Not corrupt: unsupported.
      std::snprintf(problem, sizeof problem,
                    "unsupported JPEG colour space %s (%d components): grey, YCbCr and RGB JPEGs are decoded",
                    info.jpeg_color_space == JCS_CMYK ? "CMYK" : "YCCK", info.num_components);
    } else {
      bool allocated = true;
      try {
        pixels->resize(static_cast<size_t>(width) * static_cast<size_t>(height));
      } catch (const std::bad_alloc&) {
        allocated = false;
        std::snprintf(problem, sizeof problem, "cannot allocate %d x %d pixels", width, height);
      }
      if (allocated) {
        info.out_color_space = JCS_GRAYSCALE;
        jpeg_start_decompress(&info);
        while (info.output_scanline < info.output_height) {
          JSAMPROW row = pixels->data() + static_cast<size_t>(info.output_scanline) * static_cast<size_t>(width);
          jpeg_read_scanlines(&info, &row, 1);
        }
        jpeg_finish_decompress(&info);
      }
    }
  } else {
    std::snprintf(problem, sizeof problem, "corrupt JPEG (%zu bytes): %s", size, errors.message);
  }
  jpeg_destroy_decompress(&info);
  return problem;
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
    const std::string problem = DecodeJpeg(encoded.data.data(), encoded.data.size(),
                                           encoded.width, encoded.height, &image.pixels);
    if (!problem.empty()) throw ImageDecodeError(where + problem);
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
