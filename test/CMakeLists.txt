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
  # the gateway service, end to end (daemon/service, daemon/cli phone, daemon/client)
  add_subdirectory(service)
endif()

# The committed vectors are exactly what this build generates (natively and on ARMv6).
add_test(NAME proto_vectors_check
  COMMAND lodestone-proto vectors --check ${CMAKE_SOURCE_DIR}/proto/vectors)
set_tests_properties(proto_vectors_check PROPERTIES LABELS "proto" TIMEOUT 60)
