# SPDX-License-Identifier: BSD-3-Clause
# End-to-end ranging: the real firmware on simulated DW1000s (the issue's "must show" list).
lodestone_cmocka_test(NAME test_sim_ranging SOURCES test_sim_ranging.c
  LIBS lodestone_sim_ranging LABELS sim)
if(CMAKE_CROSSCOMPILING)
  # (about 50 s under qemu, the longest ARMv6 test: started first)
  set_tests_properties(test_sim_ranging PROPERTIES COST 50)
endif()

if(NOT LODESTONE_PORTABLE_ONLY)
  # The command-line contract other tools rely on: exact flags, JSON keys, exit codes.
  add_test(NAME sim_cli_contract
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_sim_cli.py
            --sim $<TARGET_FILE:lodestone-sim> --work ${CMAKE_CURRENT_BINARY_DIR}/cli)
  set_tests_properties(sim_cli_contract PROPERTIES LABELS "sim;python" TIMEOUT 300)
endif()

# Two fidelities of one scenario agree (the world model's radio level vs its fitted model).
if(TARGET lodestone_world)
  lodestone_cmocka_test(NAME test_world_fidelity SOURCES test_world_fidelity.cpp
    LIBS lodestone_world LABELS sim world)
endif()
