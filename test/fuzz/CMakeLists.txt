# SPDX-License-Identifier: BSD-3-Clause
# libFuzzer targets: one for every decoder of untrusted bytes. `make fuzz` runs each for
# FUZZ_SECONDS, seeded with the golden vectors.
function(lodestone_fuzzer name)
  add_executable(${name} ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endfunction()

lodestone_fuzzer(fuzz_frame_decoder fuzz_frame_decoder.c)
target_link_libraries(fuzz_frame_decoder PRIVATE lodestone_proto)

# Firmware decoders of untrusted bytes: UWB frames from the air, configuration files.
if(TARGET lodestone_twr)
  lodestone_fuzzer(fuzz_twr_frame fuzz_twr_frame.c)
  target_link_libraries(fuzz_twr_frame PRIVATE lodestone_twr)
  lodestone_fuzzer(fuzz_config fuzz_config.c)
  target_link_libraries(fuzz_config PRIVATE lodestone_node)
endif()
# lodestoned's session input path: link layer, session logic, content edits, recordings.
lodestone_fuzzer(fuzz_session_input fuzz_session_input.cpp)
target_link_libraries(fuzz_session_input PRIVATE lodestone_session)
# Other gateways' MQTT payloads: map segments and device calibrations, into a CrowdMap.
lodestone_fuzzer(fuzz_map_sync fuzz_map_sync.cpp)
target_link_libraries(fuzz_map_sync PRIVATE lodestone_session)
