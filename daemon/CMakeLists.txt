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

set(_cli_sources cli/main.cpp cli/args.cpp cli/common.cpp cli/cmd_replay.cpp cli/cmd_map.cpp)
if(TARGET lodestone_world)
  # The evaluation on simulated worlds (native builds: the world model is not cross-built).
  add_library(lodestone_eval STATIC eval/eval.cpp eval/report.cpp)
  target_link_libraries(lodestone_eval PUBLIC lodestone_core lodestone_world)
  target_include_directories(lodestone_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  find_package(Threads REQUIRED)
  target_link_libraries(lodestone_eval PUBLIC Threads::Threads)
  list(APPEND _cli_sources cli/cmd_eval.cpp cli/cmd_demo.cpp)
  install(FILES eval/plots.py DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone)
endif()
add_executable(lodestone ${_cli_sources})
target_link_libraries(lodestone PRIVATE lodestone_io)
if(TARGET lodestone_eval)
  target_link_libraries(lodestone PRIVATE lodestone_eval)
  target_compile_definitions(lodestone PRIVATE LODESTONE_HAVE_EVAL
    LODESTONE_PLOT_SCRIPT_SRC="${CMAKE_CURRENT_SOURCE_DIR}/eval/plots.py"
    LODESTONE_PLOT_SCRIPT_DATA="${CMAKE_INSTALL_FULL_DATADIR}/lodestone/plots.py")
endif()
install(TARGETS lodestone)
