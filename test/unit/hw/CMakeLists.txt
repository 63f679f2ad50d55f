# SPDX-License-Identifier: BSD-3-Clause
# Unit tests of hw/ (the simulated chip, channel and scheduler), mirroring its folders.
lodestone_cmocka_test(NAME test_dw1000_model SOURCES sim/test_dw1000_model.c
  LIBS lodestone_sim LABELS hw sim)
if(TARGET lodestone_world)
  lodestone_cmocka_test(NAME test_world SOURCES sim/world/test_world.cpp
    LIBS lodestone_world LABELS hw sim world)
  # started early by ctest -j (see test/service/CMakeLists.txt): 25 s sanitized
  set_tests_properties(test_world PROPERTIES COST 25)
endif()
