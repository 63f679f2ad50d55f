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
endif()
