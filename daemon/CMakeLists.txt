# SPDX-License-Identifier: BSD-3-Clause
# daemon/: the estimator core (portable: also built for ARMv6), its I/O shell and the CLI.

# The fixed-point path must be bit-identical on x86-64 and ARMv6: no contraction of a*b+c into
# fused multiply-adds anywhere in the code that feeds it.
set(_det_flags -ffp-contract=off)

# The fixed-point tables are computed at compile time: allow the constexpr evaluation enough
# steps (GCC and clang count differently).
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  set_source_files_properties(core/fixed.cpp PROPERTIES COMPILE_OPTIONS "-fconstexpr-steps=2000000000")
else()
  set_source_files_properties(core/fixed.cpp PROPERTIES COMPILE_OPTIONS "-fconstexpr-ops-limit=4000000000;-fconstexpr-loop-limit=10000000")
endif()

add_library(lodestone_core STATIC
  core/fixed.cpp
  core/magmap.cpp
  core/estimator.cpp
  core/config_keys.cpp)
target_include_directories(lodestone_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(lodestone_core PRIVATE ${_det_flags} -Wshadow -Wconversion
                       -Wno-sign-conversion)
target_compile_options(lodestone_core PUBLIC ${_det_flags})

add_library(lodestone_io STATIC
  io/error.cpp
  io/slam3d.cpp
  io/magmap_file.cpp
  io/replay.cpp)
target_link_libraries(lodestone_io PUBLIC lodestone_core)

add_executable(lodestone
  cli/main.cpp
  cli/args.cpp
  cli/common.cpp
  cli/cmd_replay.cpp
  cli/cmd_map.cpp)
target_link_libraries(lodestone PRIVATE lodestone_io)
install(TARGETS lodestone)

# The session logic every path shares (daemon workers, replay of recordings, replay --wire):
# pure, portable (ARMv6 too), on top of the estimator and the wire protocol.
add_library(lodestone_session STATIC
  session/wire.cpp
  session/clock_align.cpp
  session/session_core.cpp
  session/link.cpp
  session/content_book.cpp
  session/crowd_map.cpp
  session/recording.cpp
  sim/scenario.cpp)
target_link_libraries(lodestone_session PUBLIC lodestone_core lodestone_proto)
target_compile_options(lodestone_session PRIVATE -Wshadow -Wconversion -Wno-sign-conversion)
