#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <atomic>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <regex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "handeye/core/error.h"
#include "handeye/io/lcm_log.h"

namespace lcm {
class LCM;
}

namespace handeye::io {

/// The production bus: UDP multicast that never leaves the host (ttl=0).
constexpr const char* kDefaultLcmUrl = "udpm://239.255.76.67:7667?ttl=0";

/// The bus cannot be set up or used; what() names the URL or log, kind() is ErrorKind::kBus.
class BusError : public Error {
 public:
  explicit BusError(const std::string& message) : Error(ErrorKind::kBus, message) {}
};

/// One received message, valid only during the handler call.
struct BusMessage {
  const std::string& channel;
  const uint8_t* data;
  size_t size;
  int64_t utime;  ///< microseconds: receive time (LcmBus) or the log event's utime (replay)
};

/// What one subscription's receive queue did (QueuedLcmBus); all zero on the other buses,
/// which queue nothing.
struct QueueStats {
  int64_t received = 0;   ///< messages put in the queue
  int64_t dropped = 0;    ///< oldest messages overwritten because the queue was full
  int32_t depth = 0;      ///< waiting now
  int32_t max_depth = 0;  ///< most waiting at once
  size_t capacity = 0;
};

/// Publish/subscribe of raw LCM payloads, behind which the daemon is tested without sockets
/// (docs/architecture.md, "Planned modules"). Single-threaded: handlers run inside HandleOne()
/// on the calling thread. A handler that throws is caught and counted (handler_failures()),
/// never passed to LCM.
class Bus {
 public:
  using Handler = std::function<void(const BusMessage&)>;

  virtual ~Bus() = default;
  /// Sends `size` bytes on `channel`. `utime` (microseconds) is the stamp a record log gets.
  /// Throws BusError when the transport refuses.
  virtual void Publish(const std::string& channel, const uint8_t* data, size_t size,
                       int64_t utime) = 0;
  /// Calls `handler` for every message whose channel matches `channel_regex` as a whole, a
  /// POSIX extended regular expression (LCM's convention: "JOINT.*" matches "JOINT_STATE",
  /// "JOINT" does not; "A|B" matches exactly A or B). Throws BusError for an invalid one.
  virtual void Subscribe(const std::string& channel_regex, Handler handler) = 0;
  /// Waits at most `timeout_ms` (>= 0; std::invalid_argument otherwise) for one message and
  /// dispatches it. Returns the number of messages handled (1), 0 on timeout, -1 when a
  /// replay is exhausted.
  virtual int HandleOne(int timeout_ms) = 0;
  /// The bus clock, microseconds: wall clock for LcmBus, the current event's utime in replay.
  virtual int64_t NowUtime() const = 0;
  /// The receive queue of the subscription made with exactly `channel_regex`; zeros when the
  /// bus has no such queue.
  virtual QueueStats Queue(const std::string& /*channel_regex*/) const { return {}; }

  /// Handler calls that threw, and what the last one said.
  int64_t handler_failures() const { return handler_failures_; }
  const std::string& last_handler_error() const { return last_handler_error_; }

 protected:
  /// Calls `handler`, catching and counting whatever it throws.
  void Dispatch(const Handler& handler, const BusMessage& message);

 private:
  int64_t handler_failures_ = 0;
  std::string last_handler_error_;
};

/// lcm::LCM on a URL (udpm://..., memq://). No fallback: a URL LCM cannot open is an error.
class LcmBus final : public Bus {
 public:
  /// Throws BusError naming `url` when LCM cannot be set up on it.
  explicit LcmBus(const std::string& url = kDefaultLcmUrl);
  ~LcmBus() override;
  LcmBus(const LcmBus&) = delete;
  LcmBus& operator=(const LcmBus&) = delete;

  void Publish(const std::string& channel, const uint8_t* data, size_t size,
               int64_t utime) override;
  void Subscribe(const std::string& channel_regex, Handler handler) override;
  /// Never returns -1; throws BusError when LCM reports an error.
  int HandleOne(int timeout_ms) override;
  int64_t NowUtime() const override;
  const std::string& url() const { return url_; }

 private:
  struct Subscription;
  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::vector<std::unique_ptr<Subscription>> subscriptions_;
};

/// LCM on a URL with a receive thread: it drains LCM as messages arrive and copies each into
/// the bounded queue of its subscription (one per Subscribe call; capacity from `capacities`
/// by the exact regex, else `default_capacity`), dropping the oldest when full and counting
/// it (Queue()). HandleOne() dispatches the oldest queued message of all queues on the calling
/// thread, so handlers need no locking and a slow handler (a calibration) never makes LCM
/// drop messages unseen. After warm-up the bus allocates nothing per message: each queue slot, and
/// each subscription's dispatch buffer, keeps the storage of the largest message it held
/// (the queues hold `capacity` times the largest message). Publish() may be called from the
/// handler thread. Subscribe may be called at any time (LCM's handler list is locked).
class QueuedLcmBus final : public Bus {
 public:
  /// Throws BusError naming `url` when LCM cannot be set up on it, std::invalid_argument for
  /// a zero capacity. The receive thread starts with the first subscription.
  explicit QueuedLcmBus(const std::string& url = kDefaultLcmUrl,
                        std::map<std::string, size_t> capacities = {},
                        size_t default_capacity = 64);
  /// Stops and joins the receive thread.
  ~QueuedLcmBus() override;
  QueuedLcmBus(const QueuedLcmBus&) = delete;
  QueuedLcmBus& operator=(const QueuedLcmBus&) = delete;

  void Publish(const std::string& channel, const uint8_t* data, size_t size,
               int64_t utime) override;
  void Subscribe(const std::string& channel_regex, Handler handler) override;
  /// Queues `size` bytes on `channel` for this bus's own subscribers, as if LCM had received
  /// them at `utime`, without sending anything: how a frame grabbed in this process (a V4L2
  /// device, a video file) joins the images that LCM delivers. Same queues, same drop-oldest
  /// rule; any thread.
  void Inject(const std::string& channel, const uint8_t* data, size_t size, int64_t utime);
  /// Never returns -1; throws BusError when the receive thread saw LCM fail.
  int HandleOne(int timeout_ms) override;
  int64_t NowUtime() const override;
  QueueStats Queue(const std::string& channel_regex) const override;
  const std::string& url() const { return url_; }

 private:
  struct Slot {
    std::string channel;
    std::vector<uint8_t> data;
    int64_t utime = 0;
    uint64_t order = 0;  // arrival number over all queues
  };
  struct Subscription;
  void ReceiveLoop();

  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::map<std::string, size_t> capacities_;
  size_t default_capacity_;
  std::vector<std::unique_ptr<Subscription>> subscriptions_;  // guarded by mutex_
  mutable std::mutex mutex_;
  std::condition_variable arrived_;
  uint64_t next_order_ = 0;    // guarded by mutex_
  std::string receive_error_;  // guarded by mutex_
  std::atomic<bool> stop_{false};
  std::thread receiver_;
};

/// Options of LogReplayBus; Validate() is called by its constructor.
struct LogReplayOptions {
  /// When non-empty, everything published is also written to this log (LogWriter).
  std::string record_path;
  /// Throws std::invalid_argument naming the option when invalid.
  void Validate() const;
};

/// Replays a log deterministically with no wall clock: HandleOne() delivers the log's events
/// in time order (LogReader), skipping those no subscriber wants, and the clock is the utime of
/// the last delivered event (before the first: the first event's utime; 0 for an empty log).
/// Publish() records to the optional log and queues the message for this bus's subscribers;
/// queued messages are delivered before the next log event, in publish order. Timeouts are
/// ignored: the next event is always available at once.
class LogReplayBus final : public Bus {
 public:
  /// Throws IoError naming the path when the log cannot be read or the record log created,
  /// std::invalid_argument when the record log is the replayed log.
  explicit LogReplayBus(const std::string& log_path, const LogReplayOptions& options = {});
  ~LogReplayBus() override;

  void Publish(const std::string& channel, const uint8_t* data, size_t size,
               int64_t utime) override;
  void Subscribe(const std::string& channel_regex, Handler handler) override;
  int HandleOne(int timeout_ms) override;
  int64_t NowUtime() const override { return now_utime_; }

  /// The replayed log, for its defects.
  const LogReader& reader() const { return reader_; }
  /// Flushes and closes the record log, reporting errors (IoError). Idempotent.
  void CloseRecord();

 private:
  struct Subscription {
    std::regex pattern;
    Handler handler;
  };
  struct Pending {
    std::string channel;
    std::vector<uint8_t> data;
    int64_t utime;
  };
  // Calls every matching handler; returns how many matched.
  int Deliver(const std::string& channel, const uint8_t* data, size_t size, int64_t utime);

  LogReader reader_;
  std::unique_ptr<LogWriter> record_;
  std::deque<Subscription> subscriptions_;  // deque: a handler may subscribe mid-delivery
  std::deque<Pending> pending_;
  size_t next_event_ = 0;
  int64_t now_utime_ = 0;
  LogEvent event_;  // payload buffer reused across events
};

}  // namespace handeye::io
