# SPDX-License-Identifier: BSD-3-Clause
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
  lodestone_cmocka_test(NAME test_daemon_store SOURCES store/test_store.cpp
    LIBS lodestone_store LABELS daemon)
endif()
