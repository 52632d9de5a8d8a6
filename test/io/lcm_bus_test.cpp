#include "handeye/io/lcm_bus.h"

#include <chrono>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/io/atomic_file.h"
#include "handeye/io/lcm_log.h"
#include "support/matchers.h"
#include "support/network.h"
#include "support/temp_dir.h"

namespace handeye::io {
namespace {

using Catch::Matchers::Contains;
using test::Slurp;
using test::TempDir;

// memq and replay deliver what was published at once; bounds the loops of the tests below.
constexpr int kMaxHandleCalls = 100;

struct Received {
  std::string channel;
  std::vector<uint8_t> data;
  int64_t utime;
};

Bus::Handler Collect(std::vector<Received>* out) {
  return [out](const BusMessage& m) {
    out->push_back({m.channel, std::vector<uint8_t>(m.data, m.data + m.size), m.utime});
  };
}

std::vector<uint8_t> Payload(const std::string& text) {
  return std::vector<uint8_t>(text.begin(), text.end());
}

// Handles until `bus` has nothing more (timeout 0 or exhausted replay).
int Drain(Bus* bus) {
  int handled = 0;
  for (int i = 0; i < kMaxHandleCalls; ++i) {
    const int n = bus->HandleOne(0);
    if (n <= 0) return handled;
    handled += n;
  }
  FAIL("bus never ran dry");
  return handled;
}

TEST_CASE("memq bus: publish and subscribe by whole-channel regex", "[bus]") {
  LcmBus bus("memq://");
  std::vector<Received> joints, all, exact;
  bus.Subscribe("JOINT.*", Collect(&joints));
  bus.Subscribe(".*", Collect(&all));
  bus.Subscribe("JOINT", Collect(&exact));  // matches "JOINT" only, never "JOINT_STATE"
  const std::vector<uint8_t> a = Payload("abc"), b = Payload("image");
  bus.Publish("JOINT_STATE", a.data(), a.size(), 1);
  bus.Publish("CAMERA", b.data(), b.size(), 2);
  CHECK(Drain(&bus) == 2);
  REQUIRE(joints.size() == 1);
  CHECK(joints[0].channel == "JOINT_STATE");
  CHECK(joints[0].data == a);
  REQUIRE(all.size() == 2);
  CHECK(all[1].data == b);
  CHECK(exact.empty());
  CHECK(bus.HandleOne(0) == 0);
  CHECK(bus.handler_failures() == 0);
}

TEST_CASE("an alternation matches whole channels, and an invalid regex is refused", "[bus]") {
  // LCM anchors as ^pattern$, which alone would anchor only the outer alternatives.
  LcmBus bus("memq://");
  std::vector<Received> got;
  bus.Subscribe("JOINT|CAMERA", Collect(&got));
  const std::vector<uint8_t> a = Payload("x");
  for (const char* channel : {"JOINT_STATE", "XCAMERA", "JOINT", "CAMERA"}) {
    bus.Publish(channel, a.data(), a.size(), 1);
  }
  Drain(&bus);
  REQUIRE(got.size() == 2);
  CHECK(got[0].channel == "JOINT");
  CHECK(got[1].channel == "CAMERA");
  CHECK_THROWS_AS(bus.Subscribe("(", Collect(&got)), BusError);
  CHECK_THROWS_MATCHES(bus.Subscribe("(", Collect(&got)), Error,
                       test::HasErrorKind(ErrorKind::kBus));
  CHECK_THROWS_AS(bus.HandleOne(-1), std::invalid_argument);
}

TEST_CASE("a handler that throws is counted, never propagated", "[bus]") {
  LcmBus bus("memq://");
  std::vector<Received> after;
  bus.Subscribe("X", [](const BusMessage&) { throw std::runtime_error("bad joint 'j7'"); });
  bus.Subscribe("X", Collect(&after));
  const std::vector<uint8_t> a = Payload("1");
  bus.Publish("X", a.data(), a.size(), 0);
  bus.Publish("X", a.data(), a.size(), 0);
  CHECK_NOTHROW(Drain(&bus));
  CHECK(bus.handler_failures() == 2);
  CHECK_THAT(bus.last_handler_error(), Contains("'X'") && Contains("bad joint 'j7'"));
  CHECK(after.size() == 2);
}

TEST_CASE("an LCM URL that cannot be opened is an error naming it", "[bus]") {
  CHECK_THROWS_AS(LcmBus("nonsense://x"), BusError);
  CHECK_THROWS_MATCHES(LcmBus("nonsense://x"), Error, test::HasErrorKind(ErrorKind::kBus));
  CHECK_THROWS_WITH(LcmBus("nonsense://x"), Contains("'nonsense://x'"));
}

void WriteLog(const std::string& path) {
  LogWriter writer(path);
  const std::vector<uint8_t> j = Payload("joint"), c = Payload("camera");
  writer.Write(2000, "CAMERA", c.data(), c.size());
  writer.Write(1000, "JOINT_STATE", j.data(), j.size());
  writer.Write(1500, "OTHER", j.data(), j.size());
  writer.Write(3000, "JOINT_STATE", j.data(), j.size());
  writer.Close();
}

TEST_CASE("log replay: time order, the event clock, -1 when exhausted", "[bus]") {
  TempDir dir;
  WriteLog(dir.Path("in.lcmlog"));
  LogReplayBus bus(dir.Path("in.lcmlog"));
  CHECK(bus.NowUtime() == 1000);
  std::vector<Received> got;
  std::vector<int64_t> clock_in_handler;
  bus.Subscribe("JOINT_STATE|CAMERA", [&](const BusMessage& m) {
    got.push_back({m.channel, {}, m.utime});
    clock_in_handler.push_back(bus.NowUtime());
  });
  CHECK(bus.HandleOne(1000) == 1);
  CHECK(bus.HandleOne(1000) == 1);  // skips OTHER (1500), nobody wants it
  CHECK(bus.NowUtime() == 2000);
  CHECK(bus.HandleOne(1000) == 1);
  CHECK(bus.HandleOne(1000) == -1);
  CHECK(bus.HandleOne(1000) == -1);
  REQUIRE(got.size() == 3);
  CHECK(got[0].utime == 1000);
  CHECK(got[1].channel == "CAMERA");
  CHECK(got[2].utime == 3000);
  CHECK(clock_in_handler == std::vector<int64_t>{1000, 2000, 3000});
}

TEST_CASE("log replay is deterministic and records what is published", "[bus]") {
  TempDir dir;
  WriteLog(dir.Path("in.lcmlog"));
  // A "daemon" that answers every joint state with an estimate stamped by the bus clock.
  auto run = [&](const std::string& record, std::vector<Received>* estimates) {
    LogReplayOptions options;
    options.record_path = record;
    LogReplayBus bus(dir.Path("in.lcmlog"), options);
    bus.Subscribe("JOINT_STATE", [&bus](const BusMessage& m) {
      const std::vector<uint8_t> reply = Payload("estimate@" + std::to_string(m.utime));
      bus.Publish("HANDEYE_ESTIMATE", reply.data(), reply.size(), bus.NowUtime());
    });
    bus.Subscribe("HANDEYE_ESTIMATE", Collect(estimates));
    while (bus.HandleOne(0) >= 0) {
    }
    bus.CloseRecord();
  };
  std::vector<Received> first, second;
  run(dir.Path("rec1.lcmlog"), &first);
  run(dir.Path("rec2.lcmlog"), &second);
  REQUIRE(first.size() == 2);
  CHECK(first[0].data == Payload("estimate@1000"));
  CHECK(first[1].utime == 3000);
  CHECK(Slurp(dir.Path("rec1.lcmlog")) == Slurp(dir.Path("rec2.lcmlog")));

  LogReader record(dir.Path("rec1.lcmlog"));
  REQUIRE(record.size() == 2);
  CHECK(record.Info(0).channel == "HANDEYE_ESTIMATE");
  CHECK(record.Info(0).utime == 1000);
  CHECK(record.Info(1).utime == 3000);
  std::vector<uint8_t> data;
  record.ReadData(1, &data);
  CHECK(data == Payload("estimate@3000"));
}

TEST_CASE("log replay of a missing log or a bad regex is an error naming it", "[bus]") {
  TempDir dir;
  CHECK_THROWS_WITH(LogReplayBus(dir.Path("none.lcmlog")), Contains("none.lcmlog"));
  WriteLog(dir.Path("in.lcmlog"));
  LogReplayBus bus(dir.Path("in.lcmlog"));
  CHECK_THROWS_WITH(bus.Subscribe("(", [](const BusMessage&) {}), Contains("regex '('"));
  CHECK(bus.reader().defects().empty());
  LogReplayOptions options;
  options.record_path = dir.Path("./in.lcmlog");
  CHECK_THROWS_WITH(LogReplayBus(dir.Path("in.lcmlog"), options),
                    Contains("is the replayed log"));
  CHECK(LogReader(dir.Path("in.lcmlog")).size() == 4);  // untouched
}

// Waits (at most 5 s) until the receive thread of `bus` has queued `n` messages on `regex`.
void AwaitReceived(const QueuedLcmBus& bus, const std::string& regex, int64_t n) {
  for (int i = 0; i < 5000 && bus.Queue(regex).received < n; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  REQUIRE(bus.Queue(regex).received == n);
}

TEST_CASE("queued bus: received on its own thread, handled on the caller's, in arrival order",
          "[bus][queued]") {
  QueuedLcmBus bus("memq://");
  std::vector<Received> joints, images;
  std::vector<std::thread::id> threads;
  bus.Subscribe("JOINT_STATE", [&](const BusMessage& m) {
    threads.push_back(std::this_thread::get_id());
    joints.push_back({m.channel, std::vector<uint8_t>(m.data, m.data + m.size), m.utime});
  });
  bus.Subscribe("CAMERA", Collect(&images));
  std::vector<std::string> order;
  for (int i = 0; i < 6; ++i) {
    const std::string channel = i % 3 == 2 ? "CAMERA" : "JOINT_STATE";
    const std::vector<uint8_t> p = Payload(std::to_string(i));
    bus.Publish(channel, p.data(), p.size(), 0);
  }
  AwaitReceived(bus, "JOINT_STATE", 4);
  AwaitReceived(bus, "CAMERA", 2);
  std::vector<std::string> handled;
  bus.Subscribe(".*", [&handled](const BusMessage& m) {
    handled.push_back(std::string(m.data, m.data + m.size));
  });
  CHECK(bus.Queue("JOINT_STATE").depth == 4);
  while (bus.HandleOne(0) > 0) {
  }
  REQUIRE(joints.size() == 4);
  REQUIRE(images.size() == 2);
  for (const std::thread::id& id : threads) CHECK(id == std::this_thread::get_id());
  // Across the queues, the oldest first: 0 1 (joints) 2 (image) 3 4 5.
  std::vector<std::string> seen;
  for (const Received& r : joints) seen.emplace_back(r.data.begin(), r.data.end());
  CHECK(seen == std::vector<std::string>{"0", "1", "3", "4"});
  CHECK(images[0].data == Payload("2"));
  CHECK(joints[0].utime > 0);
  CHECK(bus.Queue("JOINT_STATE").depth == 0);
  CHECK(bus.Queue("JOINT_STATE").max_depth == 4);
  CHECK(bus.Queue("NOT_SUBSCRIBED").capacity == 0);
  CHECK(bus.HandleOne(10) == 0);  // a timeout, nothing queued
  CHECK_THROWS_AS(bus.HandleOne(-1), std::invalid_argument);
}

TEST_CASE("queued bus: a full queue drops its oldest, counted, and reuses its storage",
          "[bus][queued]") {
  QueuedLcmBus bus("memq://", {{"CAMERA", 3}}, 64);
  std::vector<std::string> got;
  std::set<const uint8_t*> buffers;
  bus.Subscribe("CAMERA", [&](const BusMessage& m) {
    got.emplace_back(m.data, m.data + m.size);
    buffers.insert(m.data);
  });
  CHECK(bus.Queue("CAMERA").capacity == 3);
  // Ten frames while the handler thread is busy elsewhere: the newest three are kept.
  for (int i = 0; i < 10; ++i) {
    const std::vector<uint8_t> p = Payload("frame " + std::to_string(i) + std::string(1000, 'x'));
    bus.Publish("CAMERA", p.data(), p.size(), 0);
  }
  AwaitReceived(bus, "CAMERA", 10);
  const QueueStats full = bus.Queue("CAMERA");
  CHECK(full.dropped == 7);
  CHECK(full.depth == 3);
  while (bus.HandleOne(0) > 0) {
  }
  REQUIRE(got.size() == 3);
  CHECK(got[0].rfind("frame 7", 0) == 0);
  CHECK(got[2].rfind("frame 9", 0) == 0);
  // Hundreds more of the same size, handled as they come: the handler always sees one of the
  // queue's own buffers (3 slots and the dispatch buffer), never a fresh allocation.
  for (int i = 0; i < 300; ++i) {
    const std::vector<uint8_t> p = Payload("frame " + std::to_string(i % 10) + std::string(1000, 'y'));
    bus.Publish("CAMERA", p.data(), p.size(), 0);
    while (bus.HandleOne(i % 7 == 0 ? 20 : 0) > 0) {
    }
  }
  while (bus.HandleOne(50) > 0) {
  }
  CHECK(buffers.size() <= 4);
  CHECK(bus.Queue("CAMERA").received == 310);
  CHECK(static_cast<int64_t>(got.size()) + bus.Queue("CAMERA").dropped == 310);
}

TEST_CASE("queued bus: a zero capacity is refused naming the queue", "[bus][queued]") {
  CHECK_THROWS_WITH(QueuedLcmBus("memq://", {{"CAMERA", 0}}), Contains("CAMERA"));
  CHECK_THROWS_AS(QueuedLcmBus("memq://", {}, 0), std::invalid_argument);
  CHECK_THROWS_AS(QueuedLcmBus("udpm://not-an-address:x"), BusError);
}

// Hidden ([.]): runs only when asked for by tag, from the network-namespace ctest.
TEST_CASE("udpm bus on the production URL inside a private network namespace",
          "[.][udpm]") {
  std::string others;
  const bool only_loopback = test::OnlyLoopback(&others);
  INFO("non-loopback interfaces: " << others);
  REQUIRE(only_loopback);
  LcmBus bus(kDefaultLcmUrl);
  std::vector<Received> got;
  bus.Subscribe("HANDEYE_UDPM_TEST", Collect(&got));
  const std::vector<uint8_t> a = Payload("over multicast");
  bus.Publish("HANDEYE_UDPM_TEST", a.data(), a.size(), 0);
  // Loopback delivery is immediate; the timeout only bounds a broken setup.
  for (int i = 0; i < 20 && got.empty(); ++i) bus.HandleOne(100);
  REQUIRE(got.size() == 1);
  CHECK(got[0].data == a);
  CHECK(got[0].utime > 0);
}

}  // namespace
}  // namespace handeye::io
