#pragma once

#include <ifaddrs.h>
#include <net/if.h>

#include <string>

namespace handeye::test {

/// True when every network interface is a loopback one: inside the private network namespace
/// of the udpm tests (test/io/lcm_udpm_netns.sh). The udpm tests refuse to send anywhere else;
/// *others receives the names of the other interfaces.
inline bool OnlyLoopback(std::string* others) {
  ifaddrs* list = nullptr;
  if (::getifaddrs(&list) != 0) return false;
  for (ifaddrs* a = list; a != nullptr; a = a->ifa_next) {
    if ((a->ifa_flags & IFF_LOOPBACK) == 0) *others += std::string(a->ifa_name) + " ";
  }
  ::freeifaddrs(list);
  return others->empty();
}

}  // namespace handeye::test
