# SPDX-License-Identifier: BSD-3-Clause
lodestone_cmocka_test(NAME test_proto_crc SOURCES proto/test_crc.c LIBS lodestone_proto
  LABELS proto)
lodestone_cmocka_test(NAME test_proto_frame SOURCES proto/test_frame.c LIBS lodestone_vectors
  LABELS proto)
lodestone_cmocka_test(NAME test_proto_link SOURCES proto/test_link.c LIBS lodestone_proto
  LABELS proto)
lodestone_cmocka_test(NAME test_proto_msg SOURCES proto/test_msg.c LIBS lodestone_vectors
  ARGS ${CMAKE_SOURCE_DIR}/proto/vectors LABELS proto)

# Unit tests of the other parts, mirroring their source folders.
foreach(part firmware hw daemon)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
