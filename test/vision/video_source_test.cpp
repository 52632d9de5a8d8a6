#include "handeye/vision/video_source.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <numeric>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "support/temp_dir.h"
#include "support/video_file.h"

namespace handeye::vision {
namespace {

using test::TempDir;

// `n` frames of `w` x `h`, frame k a flat grey of 20 + 15 k with a bright square that moves.
std::vector<GrayImage> Frames(int n, int w = 64, int h = 48) {
  std::vector<GrayImage> frames;
  for (int k = 0; k < n; ++k) {
    GrayImage f{w, h, std::vector<uint8_t>(static_cast<size_t>(w * h), static_cast<uint8_t>(20 + 15 * k))};
    for (int y = 8; y < 24; ++y) {
      for (int x = 2 * k; x < 2 * k + 16; ++x) f.pixels[static_cast<size_t>(y * w + x)] = 250;
    }
    frames.push_back(std::move(f));
  }
  return frames;
}

double Mean(const GrayImage& f) {
  return std::accumulate(f.pixels.begin(), f.pixels.end(), 0.0) / static_cast<double>(f.pixels.size());
}

TEST_CASE("a video file's frames come back grey, in order and at its size, then its end is said",
          "[video_source]") {
  TempDir dir("video_source");
  const std::vector<GrayImage> written = Frames(12);
  test::WriteVideo(dir.Path("clip.avi"), written, 10.0);
  VideoSource source(VideoSourceSpec::Parse("video:" + dir.Path("clip.avi")), /*paced=*/false);
  CHECK(source.width() == 64);
  CHECK(source.height() == 48);
  CHECK(source.fps() == Approx(10.0));
  GrayImage frame;
  for (size_t k = 0; k < written.size(); ++k) {
    INFO("frame " << k);
    REQUIRE(source.Read(&frame));
    REQUIRE(frame.width == 64);
    REQUIRE(frame.height == 48);
    REQUIRE(frame.pixels.size() == 64u * 48u);
    CHECK(std::abs(Mean(frame) - Mean(written[k])) < 2.0);  // JPEG
    CHECK(source.end_reason().empty());
  }
  CHECK_FALSE(source.Read(&frame));
  CHECK(source.end_reason() == "video:" + dir.Path("clip.avi") + ": end of the file after 12 frames");
  CHECK_FALSE(source.Read(&frame));  // finished for good
  CHECK(source.frames_read() == 12);
}

TEST_CASE("a video file is read at its frame rate, as a camera delivers it", "[video_source]") {
  TempDir dir("video_source");
  test::WriteVideo(dir.Path("clip.avi"), Frames(6), 20.0);
  VideoSource source(VideoSourceSpec::Parse("video:" + dir.Path("clip.avi")));
  GrayImage frame;
  REQUIRE(source.Read(&frame));
  const auto first = std::chrono::steady_clock::now();
  for (int k = 1; k < 6; ++k) REQUIRE(source.Read(&frame));
  // Frame 5 no earlier than 5 periods after frame 0 (a lower bound only: a slow machine is late,
  // never early).
  CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - first).count() >= 0.24);
}

TEST_CASE("a video source that cannot be used is refused with what and where", "[video_source]") {
  TempDir dir("video_source");
  auto message_of = [](const VideoSourceSpec& spec) {
    try {
      VideoSource source(spec, false);
    } catch (const VideoSourceError& e) {
      return std::string(e.what());
    }
    return std::string("opened");
  };
  CHECK(message_of({VideoSourceSpec::Kind::kVideoFile, dir.Path("missing.avi")}) ==
        "video:" + dir.Path("missing.avi") + ": no such file");
  {
    std::ofstream garbage(dir.Path("garbage.avi"), std::ios::binary);
    for (int i = 0; i < 4096; ++i) garbage.put(static_cast<char>((i * 7919) & 0xff));
  }
  CHECK(message_of({VideoSourceSpec::Kind::kVideoFile, dir.Path("garbage.avi")}) ==
        "video:" + dir.Path("garbage.avi") + ": OpenCV cannot open it as a video");
  CHECK(message_of({VideoSourceSpec::Kind::kVideoFile, dir.Path("")}).find("not a regular file") !=
        std::string::npos);
  CHECK(message_of({VideoSourceSpec::Kind::kV4l2, "/dev/video-none"}) == "v4l2:/dev/video-none: no such device");
  CHECK(message_of({VideoSourceSpec::Kind::kV4l2, dir.Path("garbage.avi")}).find("not a character device") !=
        std::string::npos);
  // A character device that is not a camera.
  CHECK(message_of({VideoSourceSpec::Kind::kV4l2, "/dev/null"}) ==
        "v4l2:/dev/null: OpenCV cannot open it as a V4L2 capture device");

  CHECK_THROWS_WITH(VideoSourceSpec::Parse("camera0"), Catch::Contains("use video:FILE or v4l2:DEVICE"));
  CHECK_THROWS_WITH(VideoSourceSpec::Parse("video:"), Catch::Contains("names no file or device"));
  CHECK(VideoSourceSpec::Parse("v4l2:/dev/video0").kind == VideoSourceSpec::Kind::kV4l2);
  CHECK(VideoSourceSpec::Parse("v4l2:/dev/video0").ToString() == "v4l2:/dev/video0");
}

}  // namespace
}  // namespace handeye::vision
