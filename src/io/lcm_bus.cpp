#include "handeye/io/lcm_bus.h"

#include <sys/time.h>

#include <algorithm>
#include <chrono>
#include <exception>
#include <filesystem>
#include <limits>
#include <regex>
#include <stdexcept>
#include <string>
#include <utility>

#include <lcm/lcm-cpp.hpp>

namespace handeye::io {
namespace {

// `pattern` as a whole-channel POSIX extended expression: LCM anchors it as ^pattern$, which
// without the group would anchor only the first and last alternative of "A|B".
std::string WholeChannel(const std::string& pattern) { return "(" + pattern + ")"; }

std::regex CompileChannelRegex(const std::string& pattern, const std::string& where) {
  try {
    return std::regex(WholeChannel(pattern), std::regex::extended);
  } catch (const std::regex_error& e) {
    throw BusError(where + ": channel regex '" + pattern + "' is invalid: " + e.what());
  }
}

// Microseconds since the epoch: the clock LCM stamps received messages with.
int64_t WallClockUtime() {
  timeval tv{};
  ::gettimeofday(&tv, nullptr);
  return int64_t{tv.tv_sec} * 1000000 + tv.tv_usec;
}

void PublishOn(lcm::LCM& lcm, const std::string& url, const std::string& channel,
               const uint8_t* data, size_t size) {
  if (size > std::numeric_limits<unsigned int>::max() ||
      lcm.publish(channel, data, static_cast<unsigned int>(size)) != 0) {
    throw BusError("LCM on '" + url + "' failed to publish " + std::to_string(size) +
                   " bytes on '" + channel + "'");
  }
}

}  // namespace

void Bus::Dispatch(const Handler& handler, const BusMessage& message) {
  try {
    handler(message);
  } catch (const std::exception& e) {
    ++handler_failures_;
    last_handler_error_ = "handler on '" + message.channel + "' threw: " + e.what();
  } catch (...) {
    ++handler_failures_;
    last_handler_error_ = "handler on '" + message.channel + "' threw a non-exception";
  }
}

// Owned by LcmBus, so that the pointer handed to LCM as context stays valid.
struct LcmBus::Subscription {
  LcmBus* bus;
  Handler handler;

  static void OnMessage(const lcm::ReceiveBuffer* buffer, const std::string& channel,
                        Subscription* self) {
    const BusMessage message{channel, static_cast<const uint8_t*>(buffer->data),
                             static_cast<size_t>(buffer->data_size), buffer->recv_utime};
    self->bus->Dispatch(self->handler, message);
  }
};

LcmBus::LcmBus(const std::string& url) : url_(url), lcm_(std::make_unique<lcm::LCM>(url)) {
  if (!lcm_->good()) throw BusError("LCM cannot be set up on URL '" + url + "'");
}

LcmBus::~LcmBus() = default;

void LcmBus::Publish(const std::string& channel, const uint8_t* data, size_t size,
                     int64_t /*utime: LCM stamps on receipt*/) {
  PublishOn(*lcm_, url_, channel, data, size);
}

void LcmBus::Subscribe(const std::string& channel_regex, Handler handler) {
  // LCM prints and accepts an invalid expression (the subscription then never matches).
  CompileChannelRegex(channel_regex, "LCM on '" + url_ + "'");
  subscriptions_.push_back(std::make_unique<Subscription>(Subscription{this, std::move(handler)}));
  if (lcm_->subscribeFunction(WholeChannel(channel_regex), &Subscription::OnMessage,
                              subscriptions_.back().get()) == nullptr) {
    subscriptions_.pop_back();
    throw BusError("LCM on '" + url_ + "' cannot subscribe to '" + channel_regex + "'");
  }
}

int LcmBus::HandleOne(int timeout_ms) {
  if (timeout_ms < 0) throw std::invalid_argument("LcmBus::HandleOne: timeout_ms must be >= 0");
  const int result = lcm_->handleTimeout(timeout_ms);
  if (result < 0) throw BusError("LCM on '" + url_ + "' failed while handling a message");
  return result > 0 ? 1 : 0;
}

int64_t LcmBus::NowUtime() const { return WallClockUtime(); }

// One subscription of QueuedLcmBus: its handler, its ring of slots and the buffer its
// message is handled from (swapped with the ring's slot, so storage stays with the queue).
struct QueuedLcmBus::Subscription {
  QueuedLcmBus* bus;
  std::string regex;
  Handler handler;
  std::vector<Slot> ring;
  size_t head = 0;   // oldest
  size_t count = 0;  // waiting
  Slot dispatch;
  QueueStats stats;

  std::regex pattern;  // regex as a whole channel, for Inject

  // With the bus's mutex held: `size` bytes into the ring, the oldest dropped when it is full.
  void Enqueue(const std::string& channel, const uint8_t* bytes, size_t size, int64_t utime) {
    if (count == ring.size()) {  // full: the oldest goes
      head = (head + 1) % ring.size();
      --count;
      ++stats.dropped;
    }
    Slot& slot = ring[(head + count) % ring.size()];
    slot.channel.assign(channel);
    slot.data.assign(bytes, bytes + size);
    slot.utime = utime;
    slot.order = bus->next_order_++;
    ++count;
    ++stats.received;
    stats.depth = static_cast<int32_t>(count);
    stats.max_depth = std::max(stats.max_depth, stats.depth);
  }

  // On the receive thread, inside LCM's handle.
  static void OnMessage(const lcm::ReceiveBuffer* buffer, const std::string& channel,
                        Subscription* self) {
    std::lock_guard<std::mutex> lock(self->bus->mutex_);
    self->Enqueue(channel, static_cast<const uint8_t*>(buffer->data), buffer->data_size,
                  buffer->recv_utime);
    self->bus->arrived_.notify_one();
  }
};

QueuedLcmBus::QueuedLcmBus(const std::string& url, std::map<std::string, size_t> capacities,
                           size_t default_capacity)
    : url_(url),
      lcm_(std::make_unique<lcm::LCM>(url)),
      capacities_(std::move(capacities)),
      default_capacity_(default_capacity) {
  if (!lcm_->good()) throw BusError("LCM cannot be set up on URL '" + url + "'");
  if (default_capacity_ == 0) {
    throw std::invalid_argument("QueuedLcmBus: default_capacity must be at least 1");
  }
  for (const auto& [regex, capacity] : capacities_) {
    if (capacity == 0) {
      throw std::invalid_argument("QueuedLcmBus: the queue of '" + regex + "' needs a capacity >= 1");
    }
  }
}

QueuedLcmBus::~QueuedLcmBus() {
  stop_ = true;
  if (receiver_.joinable()) receiver_.join();
}

void QueuedLcmBus::ReceiveLoop() {
  while (!stop_) {
    if (lcm_->handleTimeout(50) < 0) {
      std::lock_guard<std::mutex> lock(mutex_);
      receive_error_ = "LCM on '" + url_ + "' failed while receiving";
      arrived_.notify_all();
      return;
    }
  }
}

void QueuedLcmBus::Publish(const std::string& channel, const uint8_t* data, size_t size,
                           int64_t /*utime: LCM stamps on receipt*/) {
  PublishOn(*lcm_, url_, channel, data, size);
}

void QueuedLcmBus::Inject(const std::string& channel, const uint8_t* data, size_t size,
                          int64_t utime) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& sub : subscriptions_) {
    if (std::regex_match(channel, sub->pattern)) sub->Enqueue(channel, data, size, utime);
  }
  arrived_.notify_one();
}

void QueuedLcmBus::Subscribe(const std::string& channel_regex, Handler handler) {
  std::regex pattern = CompileChannelRegex(channel_regex, "LCM on '" + url_ + "'");
  const auto capacity = capacities_.find(channel_regex);
  auto sub = std::make_unique<Subscription>();
  sub->pattern = std::move(pattern);
  sub->bus = this;
  sub->regex = channel_regex;
  sub->handler = std::move(handler);
  sub->ring.resize(capacity != capacities_.end() ? capacity->second : default_capacity_);
  sub->stats.capacity = sub->ring.size();
  Subscription* raw = sub.get();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    subscriptions_.push_back(std::move(sub));
  }
  // Not under mutex_: the receive thread holds LCM's lock while it takes mutex_.
  if (lcm_->subscribeFunction(WholeChannel(channel_regex), &Subscription::OnMessage, raw) ==
      nullptr) {
    throw BusError("LCM on '" + url_ + "' cannot subscribe to '" + channel_regex + "'");
  }
  if (!receiver_.joinable()) receiver_ = std::thread([this] { ReceiveLoop(); });
}

int QueuedLcmBus::HandleOne(int timeout_ms) {
  if (timeout_ms < 0) {
    throw std::invalid_argument("QueuedLcmBus::HandleOne: timeout_ms must be >= 0");
  }
  Subscription* next = nullptr;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    auto oldest = [this]() -> Subscription* {
      Subscription* best = nullptr;
      for (const auto& sub : subscriptions_) {
        if (sub->count == 0) continue;
        if (best == nullptr || sub->ring[sub->head].order < best->ring[best->head].order) {
          best = sub.get();
        }
      }
      return best;
    };
    arrived_.wait_for(lock, std::chrono::milliseconds(timeout_ms), [&] {
      return oldest() != nullptr || !receive_error_.empty();
    });
    next = oldest();
    if (next == nullptr) {
      if (!receive_error_.empty()) throw BusError(receive_error_);
      return 0;
    }
    std::swap(next->dispatch, next->ring[next->head]);
    next->head = (next->head + 1) % next->ring.size();
    --next->count;
    next->stats.depth = static_cast<int32_t>(next->count);
  }
  const Slot& m = next->dispatch;
  Dispatch(next->handler, BusMessage{m.channel, m.data.data(), m.data.size(), m.utime});
  return 1;
}

int64_t QueuedLcmBus::NowUtime() const { return WallClockUtime(); }

QueueStats QueuedLcmBus::Queue(const std::string& channel_regex) const {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& sub : subscriptions_) {
    if (sub->regex == channel_regex) return sub->stats;
  }
  return {};
}

void LogReplayOptions::Validate() const {
  if (record_path.find('\0') != std::string::npos) {
    throw std::invalid_argument("LogReplayOptions.record_path holds a NUL byte");
  }
}

LogReplayBus::LogReplayBus(const std::string& log_path, const LogReplayOptions& options)
    : reader_(log_path) {
  options.Validate();
  std::error_code ec;
  if (!options.record_path.empty() &&
      std::filesystem::equivalent(log_path, options.record_path, ec)) {
    // Opening the record log would truncate the log being replayed.
    throw std::invalid_argument("LogReplayOptions.record_path '" + options.record_path +
                                "' is the replayed log '" + log_path + "'");
  }
  if (!options.record_path.empty()) record_ = std::make_unique<LogWriter>(options.record_path);
  if (reader_.size() > 0) now_utime_ = reader_.Info(0).utime;
}

LogReplayBus::~LogReplayBus() = default;

void LogReplayBus::CloseRecord() {
  if (record_) record_->Close();
}

void LogReplayBus::Publish(const std::string& channel, const uint8_t* data, size_t size,
                           int64_t utime) {
  if (record_) record_->Write(utime, channel, data, size);
  pending_.push_back(Pending{channel, std::vector<uint8_t>(data, data + size), utime});
}

void LogReplayBus::Subscribe(const std::string& channel_regex, Handler handler) {
  subscriptions_.push_back(Subscription{
      CompileChannelRegex(channel_regex, "log replay of '" + reader_.path() + "'"),
      std::move(handler)});
}

int LogReplayBus::Deliver(const std::string& channel, const uint8_t* data, size_t size,
                          int64_t utime) {
  int matched = 0;
  const BusMessage message{channel, data, size, utime};
  // By index: a handler may subscribe (the deque keeps earlier elements in place).
  for (size_t i = 0; i < subscriptions_.size(); ++i) {
    if (!std::regex_match(channel, subscriptions_[i].pattern)) continue;
    ++matched;
    Dispatch(subscriptions_[i].handler, message);
  }
  return matched;
}

int LogReplayBus::HandleOne(int timeout_ms) {
  // Replay never waits; the argument is checked as on the live bus.
  if (timeout_ms < 0) throw std::invalid_argument("LogReplayBus::HandleOne: timeout_ms must be >= 0");
  while (!pending_.empty()) {
    // Moved out first: a handler may publish, which appends to pending_.
    Pending message = std::move(pending_.front());
    pending_.pop_front();
    if (Deliver(message.channel, message.data.data(), message.data.size(), message.utime) > 0) {
      return 1;
    }
  }
  while (next_event_ < reader_.size()) {
    const LogEventInfo& info = reader_.Info(next_event_);
    const size_t index = next_event_++;
    now_utime_ = info.utime;
    bool wanted = false;
    for (const Subscription& s : subscriptions_) {
      if (std::regex_match(info.channel, s.pattern)) wanted = true;
    }
    if (!wanted) continue;
    reader_.ReadData(index, &event_.data);
    event_.channel = info.channel;
    Deliver(event_.channel, event_.data.data(), event_.data.size(), info.utime);
    return 1;
  }
  return -1;
}

}  // namespace handeye::io
