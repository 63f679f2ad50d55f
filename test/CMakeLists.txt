# SPDX-License-Identifier: BSD-3-Clause
# Unit tests mirror the source tree under test/unit/ (firmware/twr -> test/unit/firmware/twr).
add_subdirectory(unit)
add_subdirectory(bench)

if(NOT LODESTONE_PORTABLE_ONLY)
  # Interoperability: Google's protobuf (Python) decodes the golden vectors from the same .proto.
  find_program(LODESTONE_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
  add_test(NAME proto_python_interop
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_proto_interop.py
            --proto-dir ${CMAKE_SOURCE_DIR}/proto --vectors ${CMAKE_SOURCE_DIR}/proto/vectors
            --work ${CMAKE_CURRENT_BINARY_DIR}/python)
  set_tests_properties(proto_python_interop PROPERTIES LABELS "proto;python" TIMEOUT 120)
endif()

# The committed vectors are exactly what this build generates (natively and on ARMv6).
add_test(NAME proto_vectors_check
  COMMAND lodestone-proto vectors --check ${CMAKE_SOURCE_DIR}/proto/vectors)
set_tests_properties(proto_vectors_check PROPERTIES LABELS "proto" TIMEOUT 60)

# Cross builds: the fixed-point estimator's output is bit-identical to the native build's
# (LODESTONE_NATIVE_LODESTONE: the native lodestone binary; `make test-armv6` passes it).
if(CMAKE_CROSSCOMPILING AND LODESTONE_NATIVE_LODESTONE AND TARGET lodestone)
  set(_slam3d ${CMAKE_SOURCE_DIR}/../shared/data/slam3d/scott/0)
  add_test(NAME estimator_fixed_identical_on_armv6
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/cross/fixed_identical.sh ${LODESTONE_NATIVE_LODESTONE}
            $<TARGET_FILE:lodestone> ${LODESTONE_QEMU_ARM} ${_slam3d}
            ${CMAKE_CURRENT_BINARY_DIR}/cross)
  set_tests_properties(estimator_fixed_identical_on_armv6 PROPERTIES LABELS "daemon;cross"
    TIMEOUT 900)
endif()

# End-to-end simulation: the firmware on simulated hardware.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/sim/CMakeLists.txt)
  add_subdirectory(sim)
endif()

# `lodestone eval` end to end, one small seed (the full sweep is `make eval`).
if(TARGET lodestone_eval)
  add_test(NAME eval_cli_smoke
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval/check_eval_cli.py
            --bin $<TARGET_FILE:lodestone> --work ${CMAKE_CURRENT_BINARY_DIR}/eval-cli)
  set_tests_properties(eval_cli_smoke PROPERTIES LABELS "eval;python" TIMEOUT 900)
endif()
if(TARGET lodestone_eval)
  add_test(NAME demo_quick
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval/check_demo.py
            --bin $<TARGET_FILE:lodestone> --work ${CMAKE_CURRENT_BINARY_DIR}/demo)
  set_tests_properties(demo_quick PROPERTIES LABELS "eval;python" TIMEOUT 900)
endif()
