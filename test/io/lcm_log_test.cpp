#include "handeye/io/lcm_log.h"

#include <cstdint>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <lcm/lcm-cpp.hpp>

#include "handeye/core/synthetic.h"
#include "handeye/io/atomic_file.h"
#include "support/temp_dir.h"

namespace handeye::io {
namespace {

using Catch::Matchers::Contains;
using test::Slurp;
using test::TempDir;

struct Event {
  int64_t utime;
  std::string channel;
  std::vector<uint8_t> data;
};

// A seeded scenario: joint states every 10 ms, larger "images" every 33 ms, with payloads
// that contain the sync word now and then (the reader must not resynchronise on those).
std::vector<Event> Scenario(uint64_t seed, int count) {
  std::vector<Event> events;
  uint64_t state = seed;
  for (int i = 0; i < count; ++i) {
    Event e;
    const bool image = i % 3 == 2;
    e.utime = 1'000'000 + int64_t{i} * (image ? 33'000 : 10'000);
    e.channel = image ? "CAMERA" : "JOINT_STATE";
    e.data.resize(image ? 300 : 40);
    for (uint8_t& b : e.data) b = static_cast<uint8_t>(core::Uniform01(&state) * 256.0);
    if (i % 4 == 0) {
      const uint8_t sync[4] = {0xED, 0xA1, 0xDA, 0x01};
      std::copy(sync, sync + 4, e.data.begin() + 5);
    }
    events.push_back(e);
  }
  return events;
}

void WriteAll(const std::string& path, const std::vector<Event>& events) {
  LogWriter writer(path);
  for (const Event& e : events) writer.Write(e.utime, e.channel, e.data.data(), e.data.size());
  writer.Close();
}

std::vector<Event> ReadAll(LogReader* reader) {
  std::vector<Event> out;
  LogEvent e;
  while (reader->Next(&e)) out.push_back({e.utime, e.channel, e.data});
  return out;
}

void CheckSame(const std::vector<Event>& actual, const std::vector<Event>& expected) {
  REQUIRE(actual.size() == expected.size());
  for (size_t i = 0; i < actual.size(); ++i) {
    INFO("event " << i);
    CHECK(actual[i].utime == expected[i].utime);
    CHECK(actual[i].channel == expected[i].channel);
    CHECK(actual[i].data == expected[i].data);
  }
}

// The events of `events` sorted by utime, stable in their order.
std::vector<Event> TimeOrdered(std::vector<Event> events) {
  std::stable_sort(events.begin(), events.end(),
                   [](const Event& a, const Event& b) { return a.utime < b.utime; });
  return events;
}

TEST_CASE("log round trip", "[lcmlog]") {
  TempDir dir;
  const std::vector<Event> events = Scenario(11, 30);
  WriteAll(dir.Path("a.lcmlog"), events);
  LogReader reader(dir.Path("a.lcmlog"));
  CHECK(reader.defects().empty());
  CHECK(reader.size() == events.size());
  CheckSame(ReadAll(&reader), TimeOrdered(events));
  reader.Rewind();
  CHECK(ReadAll(&reader).size() == events.size());
}

TEST_CASE("the writer is deterministic", "[lcmlog]") {
  TempDir dir;
  const std::vector<Event> events = Scenario(3, 12);
  WriteAll(dir.Path("a.lcmlog"), events);
  WriteAll(dir.Path("b.lcmlog"), events);
  const std::string a = Slurp(dir.Path("a.lcmlog"));
  CHECK(a.size() > 0);
  CHECK(a == Slurp(dir.Path("b.lcmlog")));
  // 28-byte headers plus channels plus payloads, nothing else.
  size_t expected = 0;
  for (const Event& e : events) expected += kLcmLogHeaderBytes + e.channel.size() + e.data.size();
  CHECK(a.size() == expected);
}

TEST_CASE("out-of-order events replay in time order, stable for equal utime", "[lcmlog]") {
  TempDir dir;
  const std::vector<Event> events = {
      {300, "C", {3}}, {100, "A", {1}}, {200, "B", {2}}, {100, "A2", {4}}, {50, "Z", {}}};
  WriteAll(dir.Path("o.lcmlog"), events);
  LogReader reader(dir.Path("o.lcmlog"));
  const std::vector<Event> out = ReadAll(&reader);
  REQUIRE(out.size() == 5);
  CHECK(out[0].channel == "Z");
  CHECK(out[0].data.empty());
  CHECK(out[1].channel == "A");
  CHECK(out[2].channel == "A2");
  CHECK(out[3].channel == "B");
  CHECK(out[4].channel == "C");
  CHECK(reader.Info(1).offset < reader.Info(2).offset);
}

TEST_CASE("a truncated final event is counted with its offset", "[lcmlog]") {
  TempDir dir;
  const std::vector<Event> events = Scenario(5, 6);
  WriteAll(dir.Path("t.lcmlog"), events);
  std::string bytes = Slurp(dir.Path("t.lcmlog"));
  const size_t last_start =
      bytes.size() - (kLcmLogHeaderBytes + events.back().channel.size() + events.back().data.size());
  // Cut inside the payload, inside the header, and just after the sync word.
  for (size_t keep : {bytes.size() - 1, last_start + 10, last_start + 4}) {
    INFO("kept " << keep << " bytes");
    dir.Write("cut.lcmlog", bytes.substr(0, keep));
    LogReader reader(dir.Path("cut.lcmlog"));
    CHECK(reader.size() == events.size() - 1);
    CHECK(reader.truncated_events() == 1);
    CHECK(reader.garbage_stretches() == 0);
    REQUIRE(reader.defects().size() == 1);
    CHECK(reader.defects()[0].offset == static_cast<int64_t>(last_start));
    CHECK(reader.defects()[0].length == static_cast<int64_t>(keep - last_start));
    CHECK_THAT(reader.defects()[0].message,
               Contains("truncated event at byte " + std::to_string(last_start)));
    std::vector<Event> expected(events.begin(), events.end() - 1);
    CheckSame(ReadAll(&reader), TimeOrdered(expected));
  }
}

TEST_CASE("garbage between events is skipped and reported", "[lcmlog]") {
  TempDir dir;
  const std::vector<Event> events = Scenario(9, 4);
  std::string log;
  std::vector<size_t> garbage_at;
  uint64_t state = 99;
  for (size_t i = 0; i < events.size(); ++i) {
    WriteAll(dir.Path("one.lcmlog"), {events[i]});
    log += Slurp(dir.Path("one.lcmlog"));
    if (i == 1 || i == 2) {
      garbage_at.push_back(log.size());
      // Random bytes and a false sync word followed by an implausible header.
      for (int k = 0; k < 37; ++k) log += static_cast<char>(core::Uniform01(&state) * 256.0);
      log += std::string("\xED\xA1\xDA\x01", 4) + std::string(30, '\xff');
    }
  }
  dir.Write("g.lcmlog", log);
  LogReader reader(dir.Path("g.lcmlog"));
  CHECK(reader.truncated_events() == 0);
  REQUIRE(reader.garbage_stretches() == 2);
  CHECK(reader.defects()[0].offset == static_cast<int64_t>(garbage_at[0]));
  CHECK(reader.defects()[0].length == 37 + 34);
  CHECK(reader.defects()[1].offset == static_cast<int64_t>(garbage_at[1]));
  CHECK_THAT(reader.defects()[0].message, Contains("garbage at byte"));
  CheckSame(ReadAll(&reader), TimeOrdered(events));
}

TEST_CASE("a data length that runs over the next event is a defect, not a payload", "[lcmlog]") {
  // The first event's length field is inflated so that its "payload" would swallow the
  // second event (and part of the third); a reader trusting it would lose both silently.
  TempDir dir;
  const std::vector<Event> events = Scenario(5, 4);
  WriteAll(dir.Path("ok.lcmlog"), events);
  std::string log = Slurp(dir.Path("ok.lcmlog"));
  const size_t length_field = 24;  // sync 4 + event number 8 + utime 8 + channel length 4
  const uint32_t inflated = static_cast<uint32_t>(events[0].data.size() + 100);
  for (int b = 0; b < 4; ++b) log[length_field + b] = static_cast<char>((inflated >> (24 - 8 * b)) & 0xff);
  dir.Write("inflated.lcmlog", log);
  LogReader reader(dir.Path("inflated.lcmlog"));
  REQUIRE(reader.garbage_stretches() == 1);
  CHECK(reader.defects()[0].offset == 0);
  CHECK_THAT(reader.defects()[0].message, Contains("runs over the event at byte"));
  const std::vector<Event> rest(events.begin() + 1, events.end());
  CheckSame(ReadAll(&reader), TimeOrdered(rest));
}

TEST_CASE("an empty file has no events and no defects", "[lcmlog]") {
  TempDir dir;
  LogReader reader(dir.Write("empty.lcmlog", ""));
  CHECK(reader.size() == 0);
  CHECK(reader.defects().empty());
  LogEvent e;
  CHECK_FALSE(reader.Next(&e));
}

TEST_CASE("a file of garbage only is one garbage stretch", "[lcmlog]") {
  TempDir dir;
  LogReader reader(dir.Write("junk.lcmlog", std::string(100, 'x')));
  CHECK(reader.size() == 0);
  REQUIRE(reader.garbage_stretches() == 1);
  CHECK(reader.defects()[0].length == 100);
}

TEST_CASE("a missing log names its path", "[lcmlog]") {
  TempDir dir;
  const std::string path = dir.Path("missing.lcmlog");
  CHECK_THROWS_AS(LogReader(path), IoError);
  CHECK_THROWS_WITH(LogReader(path), Contains(path));
  CHECK_THROWS_WITH(LogWriter(dir.Path("no/such/dir/x.lcmlog")), Contains("no/such/dir"));
}

TEST_CASE("the writer rejects bad channels", "[lcmlog]") {
  TempDir dir;
  LogWriter writer(dir.Path("w.lcmlog"));
  const uint8_t byte = 1;
  CHECK_THROWS_WITH(writer.Write(0, "", &byte, 1), Contains("channel '' has 0 bytes"));
  CHECK_THROWS_AS(writer.Write(0, std::string(300, 'c'), &byte, 1), std::invalid_argument);
  writer.Close();
  CHECK(writer.events_written() == 0);
}

TEST_CASE("files written by lcm::LogFile are read by LogReader", "[lcmlog]") {
  TempDir dir;
  const std::string path = dir.Path("lcm.lcmlog");
  const std::vector<Event> events = Scenario(21, 15);
  {
    lcm::LogFile log(path, "w");
    REQUIRE(log.good());
    for (const Event& e : events) {
      lcm::LogEvent le;
      le.eventnum = 0;
      le.timestamp = e.utime;
      le.channel = e.channel;
      le.datalen = static_cast<int32_t>(e.data.size());
      le.data = const_cast<uint8_t*>(e.data.data());
      REQUIRE(log.writeEvent(&le) == 0);
    }
  }
  LogReader reader(path);
  CHECK(reader.defects().empty());
  CheckSame(ReadAll(&reader), TimeOrdered(events));
}

TEST_CASE("files written by LogWriter are read by lcm::LogFile", "[lcmlog]") {
  TempDir dir;
  const std::string path = dir.Path("ours.lcmlog");
  const std::vector<Event> events = Scenario(22, 15);
  WriteAll(path, events);
  lcm::LogFile log(path, "r");
  REQUIRE(log.good());
  std::vector<Event> read;
  while (const lcm::LogEvent* le = log.readNextEvent()) {
    const auto* data = static_cast<const uint8_t*>(le->data);
    read.push_back({le->timestamp, le->channel,
                    std::vector<uint8_t>(data, data + le->datalen)});
    CHECK(le->eventnum == static_cast<int64_t>(read.size() - 1));
  }
  CheckSame(read, events);  // lcm::LogFile reads in file order
}

}  // namespace
}  // namespace handeye::io
