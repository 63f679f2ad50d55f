# SPDX-License-Identifier: BSD-3-Clause
# Project-wide flags and helpers.

# Warnings are errors everywhere; -Wconversion on the pure cores (lodestone_core()).
add_compile_options(-Wall -Wextra -Werror)

if(LODESTONE_SANITIZE)
  set(_san -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  # Asserts stay on (Debug: no NDEBUG). C and the code where the tests spend their CPU
  # (lodestone_hot()) build at -O1, as AddressSanitizer's documentation advises for usable speed;
  # at -O0, a Debug tree's default, test_world took 122 s of a fresh-clone CI run, at -O1 25 s.
  # The rest is C++ that the tests barely run, at -Og: with everything at -O1 the build took
  # 915 s of CPU (459 s on 2 cores), this way 582 s (292 s), and the tests take as long.
  add_compile_options(${_san} $<$<COMPILE_LANGUAGE:C>:-O1> $<$<COMPILE_LANGUAGE:CXX>:-Og>)
  add_link_options(${_san})
endif()

# Code where the tests spend their CPU (the estimator, the simulated world): -O1 in the sanitized
# tree, not its -Og. A no-op in every other build.
function(lodestone_hot target)
  if(LODESTONE_SANITIZE)
    target_compile_options(${target} PRIVATE -O1)
  endif()
endfunction()

if(LODESTONE_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "LODESTONE_FUZZ needs clang (configure with CC=clang CXX=clang++)")
  endif()
  # Everything is instrumented for coverage; only fuzz targets link libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Mark a target as a pure core: stricter warnings.
function(lodestone_core target)
  target_compile_options(${target} PRIVATE -Wconversion -Wsign-conversion -Wshadow
                         -Wstrict-prototypes $<$<COMPILE_LANGUAGE:C>:-Wmissing-prototypes>)
endfunction()

# CMocka, natively from Debian's libcmocka-dev, for ARMv6 from the library built by
# scripts/armv6-cmocka.sh into LODESTONE_CMOCKA_ROOT.
function(lodestone_find_cmocka)
  if(TARGET lodestone::cmocka)
    return()
  endif()
  if(CMAKE_CROSSCOMPILING)
    find_library(CMOCKA_LIB NAMES cmocka-static cmocka PATHS ${LODESTONE_CMOCKA_ROOT}/lib
                 NO_DEFAULT_PATH REQUIRED)
    add_library(lodestone::cmocka STATIC IMPORTED GLOBAL)
    set_target_properties(lodestone::cmocka PROPERTIES IMPORTED_LOCATION ${CMOCKA_LIB}
                          INTERFACE_INCLUDE_DIRECTORIES ${LODESTONE_CMOCKA_ROOT}/include)
  else()
    find_package(PkgConfig REQUIRED)
    pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET GLOBAL cmocka)
    add_library(lodestone::cmocka ALIAS PkgConfig::CMOCKA)
  endif()
endfunction()

# lodestone_cmocka_test(NAME name SOURCES a.c ... LIBS lib ... [ARGS arg ...] [LABELS l ...]
#                       [SHARDS n])
# Builds into ${CMAKE_BINARY_DIR}/tests; cross builds run under CMAKE_CROSSCOMPILING_EMULATOR.
# SHARDS n registers the binary as n tests, name_1ofn ... name_nofn, that ctest can run side by
# side, each with `--shard I/n` (the test's main takes it: test/unit/cmocka_shard.hpp).
function(lodestone_cmocka_test)
  cmake_parse_arguments(T "" "NAME;SHARDS" "SOURCES;LIBS;ARGS;LABELS" ${ARGN})
  lodestone_find_cmocka()
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} lodestone::cmocka)
  set_target_properties(${T_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if(NOT T_SHARDS)
    add_test(NAME ${T_NAME} COMMAND ${T_NAME} ${T_ARGS})
    set_tests_properties(${T_NAME} PROPERTIES LABELS "unit;${T_LABELS}" TIMEOUT 300)
    return()
  endif()
  math(EXPR last "${T_SHARDS} - 1")
  foreach(i RANGE ${last})
    math(EXPR k "${i} + 1")
    add_test(NAME ${T_NAME}_${k}of${T_SHARDS}
             COMMAND ${T_NAME} ${T_ARGS} --shard ${i}/${T_SHARDS})
    set_tests_properties(${T_NAME}_${k}of${T_SHARDS} PROPERTIES LABELS "unit;${T_LABELS}"
                         TIMEOUT 300)
  endforeach()
endfunction()
