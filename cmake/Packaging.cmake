# The Debian package: `cpack -G DEB` in the build directory writes handeyed_<version>_<arch>.deb
# with everything `cmake --install` installs, under the prefix /usr:
#   /usr/bin/handeyed, /usr/bin/handeye, the vision module in /usr/<libdir>/handeye/,
#   /lib/systemd/system/handeyed.service, /etc/handeyed/handeyed.yaml (a conffile; both placed
#   by src/daemon/CMakeLists.txt), the SDK (shared libraries, headers, CMake package, handeye.pc),
#   the generated LCM types (C++ headers, Python packages in /usr/lib/python3/dist-packages),
#   the robots and example scenarios in /usr/share/handeyed.
# Included once, from the top CMakeLists.txt, after every install rule.

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME handeyed)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "handeyed developers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "on-line hand-eye calibration daemon on LCM, with its CLI and SDK")
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION
  "handeyed calibrates a camera against a robot (AX = XB) live on the robot controller:
it takes stations from the joint states and images on the LCM bus and publishes the
estimate, its conditioning and its status. The package also holds the handeye command
line (calibrate from pose files or LCM logs, synthetic robot worlds), the C++ SDK
(find_package(handeye), pkg-config handeye) and the generated LCM types for C++ and
Python.")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
# The install rules are relative to this prefix (bin/ is /usr/bin); src/daemon puts the
# configuration and the unit in /etc and /lib/systemd/system when it is /usr.
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
# handeyed_0.1.0-1_amd64.deb: Debian's file name, the architecture from dpkg.
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
# Installed binaries carry no symbols (Debian policy); the build tree keeps them.
set(CPACK_STRIP_FILES ON)

# Depends: from the ELF files through dpkg-shlibdeps (package dpkg-dev, which build-essential
# pulls in); it resolves the package's own libraries through their $ORIGIN RPATHs.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# A shlibs file for libhandeye_*.so.0, so that packages built against the SDK depend on this one.
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS ON)
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS_POLICY ">=")
# Not needed to run: the SDK's headers need Eigen and LCM's headers; lcm-logger and lcm-spy
# record and watch the bus; the Python types need python3.
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "libeigen3-dev, liblcm-dev, liblcm-bin, python3")

# Control files: the configuration is a conffile (an edited /etc/handeyed/handeyed.yaml
# survives upgrades); the maintainer scripts run ldconfig for the shared libraries (what CPack
# would generate without them) and tell systemd, when it runs, about the unit. Removing stops
# the daemon (it saves its state on SIGTERM); purging also deletes that state.
set(handeyed_control_dir ${CMAKE_CURRENT_BINARY_DIR}/debian-control)
file(WRITE ${handeyed_control_dir}/conffiles "/etc/handeyed/handeyed.yaml\n")
file(WRITE ${handeyed_control_dir}/postinst [[#!/bin/sh
set -e
if [ "$1" = configure ]; then
  ldconfig
  if [ -d /run/systemd/system ]; then
    systemctl --system daemon-reload >/dev/null || true
    # An upgrade restarts a running daemon on the new binary.
    if [ -n "$2" ]; then
      systemctl try-restart handeyed.service >/dev/null || true
    fi
  fi
fi
]])
file(WRITE ${handeyed_control_dir}/prerm [[#!/bin/sh
set -e
if [ "$1" = remove ] && [ -d /run/systemd/system ]; then
  systemctl stop handeyed.service >/dev/null || true
fi
]])
file(WRITE ${handeyed_control_dir}/postrm [[#!/bin/sh
set -e
case "$1" in
  remove|purge) ldconfig ;;
esac
if [ "$1" = purge ]; then
  rm -f /etc/systemd/system/multi-user.target.wants/handeyed.service
  # StateDirectory= with DynamicUser= keeps the state in /var/lib/private/handeyed.
  rm -rf /var/lib/private/handeyed /var/lib/handeyed
fi
if [ -d /run/systemd/system ]; then
  systemctl --system daemon-reload >/dev/null || true
fi
]])
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
  ${handeyed_control_dir}/conffiles ${handeyed_control_dir}/postinst
  ${handeyed_control_dir}/prerm ${handeyed_control_dir}/postrm)
# Scripts 0755 and conffiles 0644, whatever the build directory's umask.
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)

include(CPack)
