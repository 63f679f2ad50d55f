# SPDX-License-Identifier: BSD-3-Clause
# daemon/ unit tests, mirroring the source folders. The core's run natively and as ARMv6 code.
foreach(t fixed particle_filter magmap)
  lodestone_cmocka_test(NAME test_daemon_${t} SOURCES core/test_${t}.cpp LIBS lodestone_core
    LABELS daemon)
endforeach()
# The estimator's in three shards that ctest runs side by side: test_daemon_estimator_1of3 and
# so on. As ARMv6 code it runs the production filter's cases, not the double reference's: under
# qemu, which emulates the VFP in software, those took 93% of its time (the three shards 199 s,
# now 15 s); natively both run, in both trees.
if(CMAKE_CROSSCOMPILING)
  set(_estimator_args ARGS --without /double)
endif()
lodestone_cmocka_test(NAME test_daemon_estimator SOURCES core/test_estimator.cpp
  LIBS lodestone_core LABELS daemon SHARDS 3 ${_estimator_args})

# Hardware transports (daemon/transport/): native only.
if(TARGET lodestone_transport)
  lodestone_cmocka_test(NAME test_ble_client SOURCES transport/test_ble_client.cpp
    LIBS lodestone_transport lodestone_gatt LABELS daemon transport)
  # hidapi and libusb through umockdev's fake hidraw and usbdevfs nodes (its preload library).
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(UMOCKDEV REQUIRED IMPORTED_TARGET umockdev-1.0)
  find_library(UMOCKDEV_PRELOAD NAMES libumockdev-preload.so.0 libumockdev-preload.so REQUIRED)
  foreach(t hid_umockdev usb_umockdev)
    # (the HID test also runs lodestoned's HID link, service/hw_links.hpp)
    lodestone_cmocka_test(NAME test_${t} SOURCES transport/test_${t}.cpp
      LIBS lodestone_transport lodestone_service PkgConfig::UMOCKDEV
      LABELS daemon transport umockdev)
    set_tests_properties(test_${t} PROPERTIES TIMEOUT 120 ENVIRONMENT
      "LD_PRELOAD=${UMOCKDEV_PRELOAD};ASAN_OPTIONS=verify_asan_link_order=0:detect_leaks=0")
  endforeach()
endif()

# The I/O shell: file formats, read back from files the tests write into a temporary folder.
foreach(t magmap_file slam3d)
  lodestone_cmocka_test(NAME test_daemon_io_${t} SOURCES io/test_${t}.cpp LIBS lodestone_io
    LABELS daemon)
endforeach()
# Unit tests of daemon/, mirroring its folders. The session logic is portable: its tests run
# natively and as ARMv6 code under qemu; the store and the service need the native build.
lodestone_cmocka_test(NAME test_daemon_clock_align SOURCES session/test_clock_align.cpp
  LIBS lodestone_session LABELS daemon)
lodestone_cmocka_test(NAME test_daemon_link SOURCES session/test_link.cpp
  LIBS lodestone_session lodestone_vectors LABELS daemon)
lodestone_cmocka_test(NAME test_daemon_content_book SOURCES session/test_content_book.cpp
  LIBS lodestone_session LABELS daemon)
lodestone_cmocka_test(NAME test_daemon_crowd_map SOURCES session/test_crowd_map.cpp
  LIBS lodestone_session LABELS daemon)
lodestone_cmocka_test(NAME test_daemon_session_core SOURCES session/test_session_core.cpp
  LIBS lodestone_session LABELS daemon)

if(NOT LODESTONE_PORTABLE_ONLY)
  lodestone_cmocka_test(NAME test_daemon_config SOURCES service/test_config.cpp
    LIBS lodestone_service LABELS daemon)
  lodestone_cmocka_test(NAME test_daemon_worker SOURCES service/test_worker.cpp
    LIBS lodestone_service LABELS daemon)
  lodestone_cmocka_test(NAME test_daemon_map_service SOURCES service/test_map_service.cpp
    LIBS lodestone_service LABELS daemon)
  lodestone_cmocka_test(NAME test_daemon_hw_links SOURCES service/test_hw_links.cpp
    LIBS lodestone_service LABELS daemon transport)
  lodestone_cmocka_test(NAME test_daemon_store SOURCES store/test_store.cpp
    LIBS lodestone_store LABELS daemon)
  lodestone_cmocka_test(NAME test_daemon_console_model SOURCES console/test_console_model.cpp
    LIBS lodestone_console_model LABELS daemon)
  # the web console page's script, its pure functions under node (scripts/deps.sh installs it)
  find_program(LODESTONE_NODE NAMES node nodejs REQUIRED)
  add_test(NAME test_console_page
    COMMAND ${LODESTONE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/console/test_console_page.js
            ${CMAKE_SOURCE_DIR}/daemon/console/console.html)
  set_tests_properties(test_console_page PROPERTIES LABELS "daemon;unit")
endif()
