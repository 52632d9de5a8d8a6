#include "handeye/vision/image_codec.h"

#include <algorithm>
#include <cstdlib>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "handeye/core/synthetic.h"
#include "support/matchers.h"

namespace handeye::vision {
namespace {

// A smooth test image at quality 95: baseline JPEG keeps it within a few grey levels.
constexpr int kJpegMaxErrorGrey = 6;
constexpr double kJpegMeanErrorGrey = 1.5;

GrayImage TestImage(int width, int height, uint64_t seed) {
  GrayImage image;
  image.width = width;
  image.height = height;
  uint64_t state = seed;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      // A smooth gradient plus a little seeded texture.
      const double v = 40.0 + 0.3 * x + 0.4 * y + 4.0 * core::Uniform01(&state);
      image.pixels.push_back(static_cast<uint8_t>(std::min(255.0, v)));
    }
  }
  return image;
}

TEST_CASE("Raw formats round trip exactly", "[image_codec]") {
  const GrayImage image = TestImage(37, 23, 5);
  for (const PixelFormat format : {PixelFormat::kGray, PixelFormat::kRgb, PixelFormat::kBgr}) {
    const EncodedImage encoded = Encode(image, format, 1234567);
    CHECK(encoded.utime == 1234567);
    CHECK(encoded.format == format);
    CHECK(encoded.row_stride == (format == PixelFormat::kGray ? 37 : 3 * 37));
    const GrayImage decoded = Decode(encoded);
    CHECK(decoded.width == image.width);
    CHECK(decoded.height == image.height);
    CHECK(decoded.pixels == image.pixels);
  }
}

TEST_CASE("Padded rows and colour decode to grey", "[image_codec]") {
  EncodedImage encoded;
  encoded.width = 2;
  encoded.height = 2;
  encoded.row_stride = 8;  // 6 bytes of RGB and 2 of padding
  encoded.format = PixelFormat::kRgb;
  encoded.data = {255, 0, 0, 0, 255, 0, 9, 9,  //
                  0, 0, 255, 100, 100, 100, 9, 9};
  const GrayImage rgb = Decode(encoded);
  // OpenCV's weights: 0.299 R + 0.587 G + 0.114 B.
  CHECK(rgb.pixels == std::vector<uint8_t>{76, 150, 29, 100});
  encoded.format = PixelFormat::kBgr;
  const GrayImage bgr = Decode(encoded);
  CHECK(bgr.pixels == std::vector<uint8_t>{29, 150, 76, 100});
}

TEST_CASE("MJPEG round trip within a few grey levels", "[image_codec]") {
  const GrayImage image = TestImage(64, 48, 9);
  const EncodedImage encoded = Encode(image, PixelFormat::kMjpeg, 7, 95);
  CHECK(encoded.row_stride == 0);
  CHECK(encoded.data.size() < image.pixels.size());
  const GrayImage decoded = Decode(encoded);
  REQUIRE(decoded.pixels.size() == image.pixels.size());
  int max_error = 0;
  double sum = 0.0;
  for (size_t k = 0; k < image.pixels.size(); ++k) {
    const int e = std::abs(int(decoded.pixels[k]) - int(image.pixels[k]));
    max_error = std::max(max_error, e);
    sum += e;
  }
  CHECK(max_error <= kJpegMaxErrorGrey);
  CHECK(sum / static_cast<double>(image.pixels.size()) <= kJpegMeanErrorGrey);
}

// The offset of the first byte after the first two-byte marker `marker` (0xFF marker) in a JPEG.
size_t AfterMarker(const std::vector<uint8_t>& jpeg, uint8_t marker) {
  for (size_t k = 0; k + 1 < jpeg.size(); ++k) {
    if (jpeg[k] == 0xFF && jpeg[k + 1] == marker) return k + 2;
  }
  FAIL("no marker 0xFF " << int(marker));
  return 0;
}

TEST_CASE("A colour JPEG decodes to its luma", "[image_codec]") {
  // What a UVC camera sends: YCbCr with subsampled chroma. Grey in all three channels, so the
  // luma is the grey image itself.
  const GrayImage image = TestImage(64, 48, 4);
  const cv::Mat grey(image.height, image.width, CV_8UC1, const_cast<uint8_t*>(image.pixels.data()));
  cv::Mat colour;
  cv::merge(std::vector<cv::Mat>{grey, grey, grey}, colour);
  EncodedImage encoded;
  encoded.width = image.width;
  encoded.height = image.height;
  encoded.format = PixelFormat::kMjpeg;
  REQUIRE(cv::imencode(".jpg", colour, encoded.data, {cv::IMWRITE_JPEG_QUALITY, 95}));
  const GrayImage decoded = Decode(encoded);
  REQUIRE(decoded.pixels.size() == image.pixels.size());
  int max_error = 0;
  for (size_t k = 0; k < image.pixels.size(); ++k) {
    max_error = std::max(max_error, std::abs(int(decoded.pixels[k]) - int(image.pixels[k])));
  }
  CHECK(max_error <= kJpegMaxErrorGrey);
}

TEST_CASE("A JPEG that lost pixel data is corrupt; one that only has padding is not",
          "[image_codec]") {
  const EncodedImage good = Encode(TestImage(64, 48, 6), PixelFormat::kMjpeg, 42, 95);
  const size_t scan = AfterMarker(good.data, 0xDA);  // start of scan
  // The entropy-coded data ends early: libjpeg itself only warns and fills the rest with grey.
  EncodedImage cut = good;
  cut.data.resize(scan + (good.data.size() - scan) / 2);
  CHECK_THROWS_WITH(Decode(cut),
                    Catch::Contains("utime 42") && Catch::Contains("corrupt JPEG") &&
                        Catch::Contains("Premature end of JPEG file"));
  // A marker inside the data segment, as a burst of bad bytes makes.
  EncodedImage hit = good;
  const size_t middle = scan + (good.data.size() - scan) / 2;
  hit.data[middle] = 0xFF;
  hit.data[middle + 1] = 0xD0;
  CHECK_THROWS_WITH(Decode(hit), Catch::Contains("corrupt JPEG") &&
                                     Catch::Contains("premature end of data segment"));
  // Padding before the end-of-image marker: libjpeg warns of extraneous bytes, every pixel is
  // there, and the image is the one without the padding. More than a few such bytes are data
  // the decoder did not reach.
  EncodedImage padded = good;
  padded.data.insert(padded.data.end() - 2, {0x00, 0x00, 0x00});
  CHECK(Decode(padded).pixels == Decode(good).pixels);
  padded.data.insert(padded.data.end() - 2, size_t{30}, uint8_t{0x55});
  CHECK_THROWS_WITH(Decode(padded), Catch::Contains("corrupt JPEG") && Catch::Contains("extraneous bytes"));
  // Bad bytes in the middle of the data (no marker among them): the Huffman decoder loses step
  // and meets the end of the data early, or ends the scan early and leaves data over, or
  // neither (garbage that decodes: the tracker's checks and its held frames see to those).
  // Measured: 10 of these 20 bursts caught (16 if a single byte left over were refused, which
  // would refuse every frame of a camera that pads).
  int caught = 0;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    EncodedImage burst = good;
    uint64_t state = seed;
    for (size_t k = 0; k < 24; ++k) {
      burst.data[middle - 12 + k] = static_cast<uint8_t>(core::Uniform01(&state) * 255.0);  // never 0xFF
    }
    try {
      Decode(burst);
    } catch (const ImageDecodeError&) {
      ++caught;
    }
  }
  CHECK(caught >= 10);
}

// A JPEG of four components (CMYK to libjpeg) is not corrupt but unsupported, and says so. Made
// from a grey one by declaring three more components in its frame header; the header is all
// the decoder reads before it refuses the image.
TEST_CASE("A CMYK JPEG is refused as unsupported, not as corrupt", "[image_codec]") {
  EncodedImage cmyk = Encode(TestImage(16, 16, 2), PixelFormat::kMjpeg, 7, 95);
  const size_t sof = AfterMarker(cmyk.data, 0xC0);  // baseline frame header: length, P, Y, X, Nf
  REQUIRE(cmyk.data[sof + 7] == 1);
  cmyk.data[sof + 1] = static_cast<uint8_t>(cmyk.data[sof + 1] + 9);  // 3 more components, 3 bytes each
  cmyk.data[sof + 7] = 4;
  const std::vector<uint8_t> more = {2, 0x11, 0, 3, 0x11, 0, 4, 0x11, 0};
  cmyk.data.insert(cmyk.data.begin() + static_cast<ptrdiff_t>(sof + 11), more.begin(), more.end());
  CHECK_THROWS_AS(Decode(cmyk), ImageDecodeError);
  CHECK_THROWS_WITH(Decode(cmyk), Catch::Contains("utime 7") &&
                                      Catch::Contains("unsupported JPEG colour space CMYK (4 components)") &&
                                      !Catch::Contains("corrupt"));
}

TEST_CASE("Malformed images give ImageDecodeError naming the problem", "[image_codec]") {
  const EncodedImage good = Encode(TestImage(8, 4, 1), PixelFormat::kGray, 0);
  auto expect = [](const EncodedImage& e, const std::string& text) {
    CHECK_THROWS_AS(Decode(e), ImageDecodeError);
    CHECK_THROWS_MATCHES(Decode(e), Error, test::HasErrorKind(ErrorKind::kImageDecode));
    CHECK_THROWS_WITH(Decode(e), Catch::Contains(text));
  };
  EncodedImage e = good;
  e.row_stride = 7;
  expect(e, "row_stride 7");
  e = good;
  e.data.pop_back();
  expect(e, "data size 31");
  e = good;
  e.width = 0;
  expect(e, "width 0");
  e = good;
  e.height = -3;
  expect(e, "height -3");
  e = good;
  e.format = static_cast<PixelFormat>(0x56595559);  // "YUYV"
  expect(e, "unsupported pixel format");
  e = Encode(TestImage(8, 4, 1), PixelFormat::kRgb, 0);
  e.row_stride = 16;  // less than 3 x 8
  expect(e, "row_stride 16");
  EncodedImage jpeg = Encode(TestImage(16, 16, 2), PixelFormat::kMjpeg, 0);
  e = jpeg;
  e.data = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  expect(e, "corrupt JPEG");
  e = jpeg;
  e.data.clear();
  expect(e, "empty JPEG");
  e = jpeg;
  e.width = 15;
  expect(e, "JPEG is 16 x 16");
}

TEST_CASE("Encode refuses bad input", "[image_codec]") {
  GrayImage image = TestImage(4, 4, 3);
  image.pixels.pop_back();
  CHECK_THROWS_WITH(Encode(image, PixelFormat::kGray, 0), Catch::Contains("15 pixels"));
  CHECK_THROWS_WITH(Encode(TestImage(4, 4, 3), PixelFormat::kMjpeg, 0, 101),
                    Catch::Contains("jpeg_quality 101"));
}

}  // namespace
}  // namespace handeye::vision
