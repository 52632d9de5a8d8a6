#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace handeye::io {

/// The LCM log file format (as lcm-logger and lcm::LogFile write it): a sequence of events,
/// each a 28-byte big-endian header followed by the channel and the payload:
///   uint32 sync word 0xEDA1DA01, int64 event number, int64 utime (microseconds),
///   int32 channel length, int32 data length, channel bytes (no NUL), data bytes.
constexpr uint32_t kLcmLogSyncWord = 0xEDA1DA01u;
constexpr size_t kLcmLogHeaderBytes = 28;
/// Longest channel name the reader accepts (LCM itself allows 63): a longer length field is
/// taken as garbage, and so is a channel with a byte outside printable ASCII (0x20 to 0x7e).
constexpr int32_t kLcmLogMaxChannelBytes = 255;

/// Writes an LCM log. Deterministic: the same events in the same order give the same bytes
/// (event numbers count from 0). Errors throw IoError (handeye/io/atomic_file.h) naming the
/// operation and the path.
class LogWriter {
 public:
  /// Creates or truncates `path`.
  explicit LogWriter(const std::string& path);
  LogWriter(const LogWriter&) = delete;
  LogWriter& operator=(const LogWriter&) = delete;
  /// Closes the file; errors are lost here, call Close() to see them.
  ~LogWriter();

  /// Appends one event. `channel` must be 1 to kLcmLogMaxChannelBytes bytes and `size` below
  /// 2^31 (std::invalid_argument otherwise); IoError when the write fails. Precondition: not
  /// closed (checked; a violation aborts).
  void Write(int64_t utime, const std::string& channel, const uint8_t* data, size_t size);
  /// Pushes buffered events to the operating system. Precondition: not closed (checked; a
  /// violation aborts).
  void Flush();
  /// Flushes and closes; Write and Flush are then bugs. Idempotent.
  void Close();

  const std::string& path() const { return path_; }
  int64_t events_written() const { return next_event_number_; }

 private:
  std::string path_;
  std::FILE* file_ = nullptr;
  int64_t next_event_number_ = 0;
};

/// One event of a log as indexed (the payload stays in the file).
struct LogEventInfo {
  int64_t offset = 0;        ///< byte offset of the sync word in the file
  int64_t event_number = 0;  ///< as written by the producer (not used for ordering)
  int64_t utime = 0;         ///< microseconds
  std::string channel;
  int64_t data_offset = 0;  ///< byte offset of the payload
  int32_t data_size = 0;    ///< bytes
};

/// A stretch of a log that is not a complete event.
struct LogDefect {
  enum class Kind {
    kGarbage,    ///< bytes without a valid event header; skipped up to the next sync word
    kTruncated,  ///< an event header whose channel or data run past the end of the file
  };
  Kind kind = Kind::kGarbage;
  int64_t offset = 0;  ///< first byte of the stretch
  int64_t length = 0;  ///< bytes skipped
  std::string message;
};

/// One event as replayed.
struct LogEvent {
  int64_t utime = 0;  ///< microseconds
  std::string channel;
  std::vector<uint8_t> data;
};

/// Reads an LCM log written by lcm-logger, lcm::LogFile or LogWriter. The constructor indexes
/// the file (offset, utime, channel of every event; payloads are read one at a time on
/// demand, so a log of images never sits in memory whole) and records defects: garbage between
/// events is skipped by searching for the next sync word, an event whose data length runs
/// over a following event is garbage too, and a final event cut short is counted as
/// truncated. Replay order is by utime, stable in file order for equal utime.
class LogReader {
 public:
  /// Opens and indexes `path`. Throws IoError naming the path when it cannot be opened or
  /// read; a file with defects is not an error (see defects()).
  explicit LogReader(const std::string& path);
  LogReader(const LogReader&) = delete;
  LogReader& operator=(const LogReader&) = delete;
  ~LogReader();

  /// Number of complete events.
  size_t size() const { return order_.size(); }
  /// The i-th event in replay (time) order. Precondition: i < size() (checked; a violation
  /// aborts).
  const LogEventInfo& Info(size_t i) const;
  /// Reads the payload of the i-th event in replay order into `data` (its capacity is reused).
  /// Throws IoError when the read fails. Precondition: i < size() (checked; a violation
  /// aborts).
  void ReadData(size_t i, std::vector<uint8_t>* data);

  /// Replays: fills `event` with the next event in time order and returns true, or returns
  /// false when all have been replayed. Rewind() starts over.
  bool Next(LogEvent* event);
  void Rewind() { next_ = 0; }

  const std::vector<LogDefect>& defects() const { return defects_; }
  int truncated_events() const;
  int garbage_stretches() const;
  const std::string& path() const { return path_; }

 private:
  void Index();
  bool SwallowsAnEvent(int64_t offset, const LogEventInfo& info, std::string* why) const;
  // Reads exactly `size` bytes at `offset`, or fewer at the end of the file; returns the count.
  size_t ReadAt(int64_t offset, uint8_t* out, size_t size) const;
  // Parses the header at `offset`: true when it has the sync word, sane lengths, a printable
  // channel and fits in the file. `why` says what is wrong otherwise.
  bool ParseEvent(int64_t offset, LogEventInfo* info, std::string* why) const;
  // The offset of the next sync word at or after `from` that starts a valid event, or the
  // file size when there is none.
  int64_t FindEvent(int64_t from) const;

  std::string path_;
  int fd_ = -1;
  int64_t file_size_ = 0;
  std::vector<LogEventInfo> events_;  // file order
  std::vector<size_t> order_;         // indices into events_, replay order
  std::vector<LogDefect> defects_;
  size_t next_ = 0;
};

}  // namespace handeye::io
