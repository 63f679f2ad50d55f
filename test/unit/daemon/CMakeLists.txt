# SPDX-License-Identifier: BSD-3-Clause
# daemon/ unit tests, mirroring the source folders. The core's run natively and as ARMv6 code.
foreach(t fixed particle_filter)
  lodestone_cmocka_test(NAME test_daemon_${t} SOURCES core/test_${t}.cpp LIBS lodestone_core
    LABELS daemon)
endforeach()

# Hardware transports (daemon/transport/): native only.
if(TARGET lodestone_transport)
  lodestone_cmocka_test(NAME test_ble_client SOURCES transport/test_ble_client.cpp
    LIBS lodestone_transport lodestone_gatt LABELS daemon transport)
  # hidapi and libusb through umockdev's fake hidraw and usbdevfs nodes (its preload library).
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(UMOCKDEV REQUIRED IMPORTED_TARGET umockdev-1.0)
  find_library(UMOCKDEV_PRELOAD NAMES libumockdev-preload.so.0 libumockdev-preload.so REQUIRED)
  foreach(t hid_umockdev usb_umockdev)
    lodestone_cmocka_test(NAME test_${t} SOURCES transport/test_${t}.cpp
      LIBS lodestone_transport PkgConfig::UMOCKDEV LABELS daemon transport umockdev)
    set_tests_properties(test_${t} PROPERTIES TIMEOUT 120 ENVIRONMENT
      "LD_PRELOAD=${UMOCKDEV_PRELOAD};ASAN_OPTIONS=verify_asan_link_order=0:detect_leaks=0")
  endforeach()
endif()
