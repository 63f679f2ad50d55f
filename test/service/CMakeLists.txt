# SPDX-License-Identifier: BSD-3-Clause
# lodestoned end to end: live daemons, mosquitto brokers on 127.0.0.1 random ports, phones.
# Python stdlib plus the protobuf classes protoc generates (as the interop test). The long
# load run is `make load` (test_load.py with --phones 50 --seconds 600), not a ctest.
find_program(LODESTONE_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
set(_svc_args --build ${CMAKE_BINARY_DIR} --source ${CMAKE_SOURCE_DIR})
set(_trace ${CMAKE_SOURCE_DIR}/../shared/data/slam3d/scott/0)

function(lodestone_service_test name script timeout)
  add_test(NAME ${name}
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/${script} ${_svc_args}
            --work ${CMAKE_CURRENT_BINARY_DIR}/${name} ${ARGN})
  set_tests_properties(${name} PROPERTIES LABELS "service;integration" TIMEOUT ${timeout}
                       SKIP_RETURN_CODE 77)
endfunction()

lodestone_service_test(service_contracts test_service.py 300)
lodestone_service_test(service_bad_input test_bad_input.py 300)
lodestone_service_test(service_kill9 test_kill9.py 600 --rounds 100)
lodestone_service_test(service_bridge test_bridge.py 300)
lodestone_service_test(service_tls test_tls.py 300)
lodestone_service_test(service_map test_map.py 600)
lodestone_service_test(service_calibration test_calibration.py 300)
lodestone_service_test(service_replay test_replay.py 600 --trace ${_trace})
lodestone_service_test(service_load_short test_load.py 300 --phones 10 --seconds 10)
lodestone_service_test(service_console test_console.py 300)
lodestone_service_test(service_console_browser test_console_browser.py 300)
# ctest -j starts the costliest tests first. A fresh tree has no CTestCostData.txt to learn it
# from, so it ran these last, in number order, and the sanitized run ended on one of them with
# the other core idle. COST: seconds each took in the sanitized tree (-O1, 2 cores).
set_tests_properties(service_map PROPERTIES COST 78)
set_tests_properties(service_calibration PROPERTIES COST 89)
set_tests_properties(service_replay PROPERTIES COST 34)
set_tests_properties(service_kill9 PROPERTIES COST 49)
set_tests_properties(service_bad_input PROPERTIES COST 45)
set_tests_properties(service_bridge PROPERTIES COST 31)

add_test(NAME service_client_install
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_client_install.sh ${CMAKE_BINARY_DIR} ${CMAKE_SOURCE_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/client_install $<BOOL:${LODESTONE_SANITIZE}>)
set_tests_properties(service_client_install PROPERTIES LABELS "service;client" TIMEOUT 120)
