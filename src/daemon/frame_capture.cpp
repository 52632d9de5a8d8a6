#include "frame_capture.h"

#include <exception>
#include <utility>
#include <vector>

#include "handeye/io/lcm_messages.h"
#include "handeye/vision/image_codec.h"

namespace handeye::daemon {

FrameCapture::FrameCapture(std::unique_ptr<vision::VideoSource> source, io::QueuedLcmBus* bus,
                           std::string channel)
    : source_(std::move(source)), bus_(bus), channel_(std::move(channel)), thread_([this] { Run(); }) {}

FrameCapture::~FrameCapture() {
  stop_ = true;
  thread_.join();
}

std::optional<std::string> FrameCapture::TakeEnd() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (end_reason_.empty() || end_taken_) return std::nullopt;
  end_taken_ = true;
  return end_reason_;
}

void FrameCapture::Run() {
  vision::GrayImage frame;
  std::string reason;
  try {
    while (!stop_) {
      if (!source_->Read(&frame)) {
        reason = source_->end_reason();
        break;
      }
      const int64_t utime = bus_->NowUtime();
      const std::vector<uint8_t> bytes =
          io::EncodeImage(vision::Encode(frame, vision::PixelFormat::kGray, utime));
      bus_->Inject(channel_, bytes.data(), bytes.size(), utime);
      ++frames_;
    }
  } catch (const std::exception& e) {
    reason = source_->spec().ToString() + ": " + e.what();
  }
  std::lock_guard<std::mutex> lock(mutex_);
  end_reason_ = reason.empty() ? source_->spec().ToString() + ": stopped" : reason;
}

}  // namespace handeye::daemon
