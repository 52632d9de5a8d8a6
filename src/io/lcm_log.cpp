#include "handeye/io/lcm_log.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "handeye/core/error.h"
#include "handeye/io/atomic_file.h"

namespace handeye::io {
namespace {

// Resynchronisation reads the file in chunks of this many bytes.
constexpr size_t kScanChunkBytes = 64 * 1024;

void PutBigEndian(uint64_t value, int bytes, uint8_t* out) {
  for (int i = bytes - 1; i >= 0; --i) {
    out[i] = static_cast<uint8_t>(value & 0xff);
    value >>= 8;
  }
}

uint64_t GetBigEndian(const uint8_t* in, int bytes) {
  uint64_t value = 0;
  for (int i = 0; i < bytes; ++i) value = (value << 8) | in[i];
  return value;
}

bool Printable(const uint8_t* bytes, size_t size) {
  return std::all_of(bytes, bytes + size, [](uint8_t c) { return c >= 0x20 && c <= 0x7e; });
}

}  // namespace

LogWriter::LogWriter(const std::string& path) : path_(path) {
  file_ = std::fopen(path.c_str(), "wb");
  if (file_ == nullptr) throw IoError("open for writing", path, errno);
}

LogWriter::~LogWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

void LogWriter::Write(int64_t utime, const std::string& channel, const uint8_t* data,
                      size_t size) {
  HANDEYE_CHECK(file_ != nullptr, "LogWriter::Write after Close");
  if (channel.empty() || channel.size() > static_cast<size_t>(kLcmLogMaxChannelBytes)) {
    throw std::invalid_argument("LogWriter " + path_ + ": channel '" + channel + "' has " +
                                std::to_string(channel.size()) + " bytes, allowed 1 to " +
                                std::to_string(kLcmLogMaxChannelBytes));
  }
  if (size > static_cast<size_t>(std::numeric_limits<int32_t>::max())) {
    throw std::invalid_argument("LogWriter " + path_ + ": event of " + std::to_string(size) +
                                " bytes on '" + channel + "' exceeds int32");
  }
  uint8_t header[kLcmLogHeaderBytes];
  PutBigEndian(kLcmLogSyncWord, 4, header);
  PutBigEndian(static_cast<uint64_t>(next_event_number_), 8, header + 4);
  PutBigEndian(static_cast<uint64_t>(utime), 8, header + 12);
  PutBigEndian(channel.size(), 4, header + 20);
  PutBigEndian(size, 4, header + 24);
  if (std::fwrite(header, 1, sizeof(header), file_) != sizeof(header) ||
      std::fwrite(channel.data(), 1, channel.size(), file_) != channel.size() ||
      (size > 0 && std::fwrite(data, 1, size, file_) != size)) {
    throw IoError("write", path_, errno);
  }
  ++next_event_number_;
}

void LogWriter::Flush() {
  HANDEYE_CHECK(file_ != nullptr, "LogWriter::Flush after Close");
  if (std::fflush(file_) != 0) throw IoError("flush", path_, errno);
}

void LogWriter::Close() {
  if (file_ == nullptr) return;
  std::FILE* file = file_;
  file_ = nullptr;
  const bool flushed = std::fflush(file) == 0;
  const int flush_errno = errno;
  const bool closed = std::fclose(file) == 0;
  if (!flushed) throw IoError("flush", path_, flush_errno);
  if (!closed) throw IoError("close", path_, errno);
}

LogReader::LogReader(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw IoError("open for reading", path, errno);
  struct stat st {};
  if (::fstat(fd_, &st) != 0) {
    const int error = errno;
    ::close(fd_);
    throw IoError("stat", path, error);
  }
  file_size_ = static_cast<int64_t>(st.st_size);
  try {
    Index();
  } catch (...) {
    ::close(fd_);
    throw;
  }
}

LogReader::~LogReader() {
  if (fd_ >= 0) ::close(fd_);
}

size_t LogReader::ReadAt(int64_t offset, uint8_t* out, size_t size) const {
  size_t done = 0;
  while (done < size) {
    const ssize_t got = ::pread(fd_, out + done, size - done, static_cast<off_t>(offset) +
                                                                  static_cast<off_t>(done));
    if (got < 0) {
      if (errno == EINTR) continue;
      throw IoError("read", path_, errno);
    }
    if (got == 0) break;
    done += static_cast<size_t>(got);
  }
  return done;
}

bool LogReader::ParseEvent(int64_t offset, LogEventInfo* info, std::string* why) const {
  uint8_t header[kLcmLogHeaderBytes];
  const size_t got = ReadAt(offset, header, sizeof(header));
  if (got < 4 || GetBigEndian(header, 4) != kLcmLogSyncWord) {
    *why = "no sync word";
    return false;
  }
  if (got < sizeof(header)) {
    *why = "header cut short: " + std::to_string(got) + " of 28 bytes";
    return false;
  }
  const auto channel_size = static_cast<int32_t>(GetBigEndian(header + 20, 4));
  const auto data_size = static_cast<int32_t>(GetBigEndian(header + 24, 4));
  if (channel_size < 1 || channel_size > kLcmLogMaxChannelBytes || data_size < 0) {
    *why = "implausible header: channel length " + std::to_string(channel_size) +
           ", data length " + std::to_string(data_size);
    return false;
  }
  const int64_t end = offset + static_cast<int64_t>(sizeof(header)) + channel_size + data_size;
  if (end > file_size_) {
    *why = "event of " + std::to_string(end - offset) + " bytes runs " +
           std::to_string(end - file_size_) + " bytes past the end of the file";
    return false;
  }
  uint8_t channel[kLcmLogMaxChannelBytes];
  const int64_t channel_offset = offset + static_cast<int64_t>(sizeof(header));
  ReadAt(channel_offset, channel, static_cast<size_t>(channel_size));
  if (!Printable(channel, static_cast<size_t>(channel_size))) {
    *why = "channel name is not printable ASCII";
    return false;
  }
  info->offset = offset;
  info->event_number = static_cast<int64_t>(GetBigEndian(header + 4, 8));
  info->utime = static_cast<int64_t>(GetBigEndian(header + 12, 8));
  info->channel.assign(reinterpret_cast<const char*>(channel), static_cast<size_t>(channel_size));
  info->data_offset = channel_offset + channel_size;
  info->data_size = data_size;
  return true;
}

int64_t LogReader::FindEvent(int64_t from) const {
  std::vector<uint8_t> chunk(kScanChunkBytes);
  LogEventInfo candidate;
  std::string why;
  for (int64_t base = from; base + 4 <= file_size_;) {
    const size_t got = ReadAt(base, chunk.data(), chunk.size());
    if (got < 4) break;
    for (size_t i = 0; i + 4 <= got; ++i) {
      if (GetBigEndian(chunk.data() + i, 4) != kLcmLogSyncWord) continue;
      const int64_t offset = base + static_cast<int64_t>(i);
      // A sync word inside a payload is a coincidence unless a whole event follows it.
      if (ParseEvent(offset, &candidate, &why)) return offset;
    }
    // The next chunk overlaps by 3 bytes so that a sync word across the boundary is seen.
    base += static_cast<int64_t>(got) - 3;
  }
  return file_size_;
}

bool LogReader::SwallowsAnEvent(int64_t offset, const LogEventInfo& info, std::string* why) const {
  // Writers put the next sync word (or the end of the file) right after every event. When
  // it is missing and a complete event starts inside this one's payload, the data length
  // is corrupt and took the following events with it.
  const int64_t end = info.data_offset + info.data_size;
  uint8_t sync[4] = {};
  if (end == file_size_ ||
      (ReadAt(end, sync, 4) == 4 && GetBigEndian(sync, 4) == kLcmLogSyncWord)) {
    return false;
  }
  const int64_t inner = FindEvent(offset + 1);
  if (inner >= end) return false;
  *why = "data length " + std::to_string(info.data_size) + " runs over the event at byte " +
         std::to_string(inner);
  return true;
}

void LogReader::Index() {
  int64_t pos = 0;
  LogEventInfo info;
  std::string why;
  while (pos < file_size_) {
    if (ParseEvent(pos, &info, &why) && !SwallowsAnEvent(pos, info, &why)) {
      events_.push_back(info);
      pos = info.data_offset + info.data_size;
      continue;
    }
    const int64_t next = FindEvent(pos + 1);
    LogDefect defect;
    defect.offset = pos;
    defect.length = next - pos;
    // Only a header with the sync word and nothing valid after it is a cut-short final event.
    uint8_t sync[4] = {};
    const bool has_sync = ReadAt(pos, sync, 4) == 4 && GetBigEndian(sync, 4) == kLcmLogSyncWord;
    defect.kind = (next == file_size_ && has_sync) ? LogDefect::Kind::kTruncated
                                                   : LogDefect::Kind::kGarbage;
    defect.message = path_ + ": " +
                     (defect.kind == LogDefect::Kind::kTruncated ? "truncated event"
                                                                 : "garbage") +
                     " at byte " + std::to_string(pos) + " (" + why + "), " +
                     std::to_string(defect.length) + " bytes skipped";
    defects_.push_back(defect);
    pos = next;
  }
  order_.resize(events_.size());
  for (size_t i = 0; i < order_.size(); ++i) order_[i] = i;
  std::stable_sort(order_.begin(), order_.end(),
                   [this](size_t a, size_t b) { return events_[a].utime < events_[b].utime; });
}

const LogEventInfo& LogReader::Info(size_t i) const {
  HANDEYE_CHECK(i < order_.size(), "LogReader: event index out of range");
  return events_[order_[i]];
}

void LogReader::ReadData(size_t i, std::vector<uint8_t>* data) {
  const LogEventInfo& info = Info(i);
  data->resize(static_cast<size_t>(info.data_size));
  if (ReadAt(info.data_offset, data->data(), data->size()) != data->size()) {
    throw IoError("read (file shrank while open)", path_, EIO);
  }
}

bool LogReader::Next(LogEvent* event) {
  if (next_ >= order_.size()) return false;
  const LogEventInfo& info = Info(next_);
  event->utime = info.utime;
  event->channel = info.channel;
  ReadData(next_, &event->data);
  ++next_;
  return true;
}

int LogReader::truncated_events() const {
  return static_cast<int>(std::count_if(defects_.begin(), defects_.end(), [](const LogDefect& d) {
    return d.kind == LogDefect::Kind::kTruncated;
  }));
}

int LogReader::garbage_stretches() const {
  return static_cast<int>(std::count_if(defects_.begin(), defects_.end(), [](const LogDefect& d) {
    return d.kind == LogDefect::Kind::kGarbage;
  }));
}

}  // namespace handeye::io
