# SPDX-License-Identifier: BSD-3-Clause
# The wire schema compiled for C with nanopb, the framing, and the lodestone-proto tool.

if(NOT LODESTONE_NANOPB_SRC OR NOT EXISTS ${LODESTONE_NANOPB_SRC}/pb_decode.c)
  message(FATAL_ERROR "LODESTONE_NANOPB_SRC must point at nanopb's runtime sources "
                      "(run `make`, which unpacks Debian's nanopb source package)")
endif()
find_program(NANOPB_GENERATOR nanopb_generator.py nanopb_generator REQUIRED)

# nanopb runtime, compiled from Debian's source package so every build (x86, ARMv6, sanitized,
# fuzzed) instruments and checks the decoder itself, not a prebuilt copy.
add_library(nanopb STATIC
  ${LODESTONE_NANOPB_SRC}/pb_common.c
  ${LODESTONE_NANOPB_SRC}/pb_encode.c
  ${LODESTONE_NANOPB_SRC}/pb_decode.c)
target_include_directories(nanopb SYSTEM PUBLIC ${LODESTONE_NANOPB_SRC})
set_target_properties(nanopb PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(_gen ${CMAKE_CURRENT_BINARY_DIR}/gen)
add_custom_command(
  OUTPUT ${_gen}/lodestone.pb.c ${_gen}/lodestone.pb.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_gen}
  COMMAND ${NANOPB_GENERATOR} -q -I ${CMAKE_CURRENT_SOURCE_DIR}
          -f ${CMAKE_CURRENT_SOURCE_DIR}/lodestone.options -D ${_gen}
          ${CMAKE_CURRENT_SOURCE_DIR}/lodestone.proto
  DEPENDS lodestone.proto lodestone.options
  COMMENT "nanopb: lodestone.proto"
  VERBATIM)

add_library(lodestone_proto STATIC
  ${_gen}/lodestone.pb.c
  c/ls_crc.c
  c/ls_frame.c
  c/ls_msg.c
  c/ls_link.c
  c/ls_json.c)
target_include_directories(lodestone_proto PUBLIC c ${_gen})
target_link_libraries(lodestone_proto PUBLIC nanopb)
set_target_properties(lodestone_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
# The generated file is nanopb's; our own files get the core warnings.
set_source_files_properties(c/ls_crc.c c/ls_frame.c c/ls_msg.c c/ls_link.c c/ls_json.c PROPERTIES
  COMPILE_OPTIONS "-Wconversion;-Wsign-conversion;-Wshadow;-Wmissing-prototypes;-Wstrict-prototypes")

add_library(lodestone_vectors STATIC tools/vectors.c)
target_include_directories(lodestone_vectors PUBLIC tools)
target_link_libraries(lodestone_vectors PUBLIC lodestone_proto)

add_executable(lodestone-proto tools/lodestone_proto.c)
target_link_libraries(lodestone-proto PRIVATE lodestone_vectors)
install(TARGETS lodestone-proto)
install(FILES lodestone.proto lodestone.options DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone/proto)
