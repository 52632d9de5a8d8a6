// What the hot path allocates: its own executable, because it replaces the global operator new
// with one that counts (every allocation of the process, between Begin() and End()).

#include <atomic>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "handeye/io/lcm_bus.h"
#include "handeye/io/lcm_messages.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace handeye::io {
namespace {

robot::JointState UrState(int64_t utime) {
  robot::JointState s;
  s.utime = utime;
  s.names = {"shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
             "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
  s.positions = {0.1, -1.5, 1.2, -0.4, 1.57, 0.3};
  s.velocities.assign(6, 0.0);
  s.efforts.assign(6, 0.0);
  return s;
}

TEST_CASE("a stream of joint states decodes without allocating once warm", "[allocation]") {
  std::vector<std::vector<uint8_t>> messages;
  for (int i = 0; i < 100; ++i) messages.push_back(EncodeJointState(UrState(1000 + i)));
  JointStateDecoder decoder;
  REQUIRE(decoder.Decode(messages[0].data(), messages[0].size()) == DecodeStatus::kOk);
  const long before = g_allocations.load();
  for (const std::vector<uint8_t>& m : messages) {
    REQUIRE(decoder.Decode(m.data(), m.size()) == DecodeStatus::kOk);
  }
  CHECK(g_allocations.load() - before == 0);
  CHECK(decoder.value().utime == 1099);
  CHECK(decoder.value().names[5] == "wrist_3_joint");
  // The one-shot decoder allocates, by construction: the reason the daemon keeps a decoder.
  const long one_shot = g_allocations.load();
  REQUIRE(DecodeJointState(messages[1].data(), messages[1].size()).ok());
  CHECK(g_allocations.load() - one_shot > 0);
}

TEST_CASE("the queued bus carries messages without allocating once warm", "[allocation]") {
  QueuedLcmBus bus("memq://", {{"JOINT_STATES", 8}});
  int64_t handled = 0;
  bus.Subscribe("JOINT_STATES", [&handled](const BusMessage&) { ++handled; });
  const std::vector<uint8_t> m = EncodeJointState(UrState(1));
  auto one = [&] {
    bus.Publish("JOINT_STATES", m.data(), m.size(), 0);
    while (bus.HandleOne(20) == 0) {
    }
  };
  for (int i = 0; i < 20; ++i) one();  // every slot and the dispatch buffer warmed
  const long before = g_allocations.load();
  for (int i = 0; i < 200; ++i) one();
  // LCM's memq provider mallocs inside C, which this count does not see; what is counted is
  // every C++ allocation of the bus, its receive thread included.
  CHECK(g_allocations.load() - before == 0);
  CHECK(handled == 220);
}

}  // namespace
}  // namespace handeye::io
