# SPDX-License-Identifier: BSD-3-Clause
# Unit tests of firmware/, mirroring its folders. All of them also run as ARMv6 code under
# qemu-arm -cpu arm1176 in the cross build.
lodestone_cmocka_test(NAME test_dw1000 SOURCES dw1000/test_dw1000.c
  LIBS lodestone_dw1000 lodestone_sim LABELS firmware)
lodestone_cmocka_test(NAME test_twr_time SOURCES twr/test_twr_time.c LIBS lodestone_twr
  LABELS firmware)
lodestone_cmocka_test(NAME test_twr_frame SOURCES twr/test_twr_frame.c LIBS lodestone_twr
  LABELS firmware)
lodestone_cmocka_test(NAME test_twr SOURCES twr/test_twr.c LIBS lodestone_twr LABELS firmware)
lodestone_cmocka_test(NAME test_config SOURCES app/test_config.c LIBS lodestone_node
  ARGS ${CMAKE_SOURCE_DIR}/hw/config LABELS firmware)
lodestone_cmocka_test(NAME test_relay_socket SOURCES app/test_relay_socket.c LIBS lodestone_app
  LABELS firmware)
lodestone_cmocka_test(NAME test_relay_hid SOURCES app/test_relay_hid.c LIBS lodestone_app
  LABELS firmware)
lodestone_cmocka_test(NAME test_gatt_server SOURCES ble/test_gatt_server.c LIBS lodestone_gatt
  LABELS firmware)
if(TARGET lodestone_bt)
  lodestone_cmocka_test(NAME test_bt_addr SOURCES ble/test_bt_addr.c LIBS lodestone_bt
    LABELS firmware)
endif()
lodestone_cmocka_test(NAME test_sdnotify SOURCES app/test_sdnotify.c LIBS lodestone_app
  LABELS firmware)

# The Linux HAL through spidev and the GPIO character device, faked in-process by umockdev
# (native only: umockdev is an x86 Debian library). Runs under umockdev's preload library.
if(NOT LODESTONE_PORTABLE_ONLY)
  find_package(PkgConfig REQUIRED)
  find_package(Threads REQUIRED)
  pkg_check_modules(UMOCKDEV REQUIRED IMPORTED_TARGET umockdev-1.0)
  find_library(UMOCKDEV_PRELOAD NAMES libumockdev-preload.so.0 libumockdev-preload.so REQUIRED)
  lodestone_cmocka_test(NAME test_hal_linux SOURCES hal/linux/test_hal_linux.c
    LIBS lodestone_app lodestone_sim PkgConfig::UMOCKDEV Threads::Threads
    LABELS firmware umockdev)
  # ASan must not insist on being first in the library list (the preload is); glib's
  # one-time allocations are not leaks of ours.
  set_tests_properties(test_hal_linux PROPERTIES TIMEOUT 60 ENVIRONMENT
    "LD_PRELOAD=${UMOCKDEV_PRELOAD};ASAN_OPTIONS=verify_asan_link_order=0:detect_leaks=0")
endif()

# The programs refuse a bad configuration file naming file, line and key (exit 2), and accept
# the samples in hw/config (--check-config touches no hardware). Under qemu in cross builds.
add_test(NAME app_refuses_bad_config
  COMMAND lodestone-tag --config ${CMAKE_CURRENT_SOURCE_DIR}/app/bad-channel.conf)
set_tests_properties(app_refuses_bad_config PROPERTIES LABELS "firmware" TIMEOUT 30
  PASS_REGULAR_EXPRESSION "bad-channel.conf:5: key 'radio.channel': 9 not in 1 \\.\\. 7")
foreach(sample beacon tag tag-tdma-2of4)
  if(sample STREQUAL "beacon")
    set(prog lodestone-beacon)
  else()
    set(prog lodestone-tag)
  endif()
  add_test(NAME app_accepts_${sample}_conf
    COMMAND ${prog} --config ${CMAKE_SOURCE_DIR}/hw/config/${sample}.conf --check-config)
  set_tests_properties(app_accepts_${sample}_conf PROPERTIES LABELS "firmware" TIMEOUT 30
    PASS_REGULAR_EXPRESSION "${sample}.conf: ok")
endforeach()
