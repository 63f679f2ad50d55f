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
lodestone_cmocka_test(NAME test_sdnotify SOURCES app/test_sdnotify.c LIBS lodestone_app
  LABELS firmware)
