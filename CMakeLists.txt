# SPDX-License-Identifier: BSD-3-Clause
# Lodestone. Users type `make` targets (see Makefile); this is what they drive.
cmake_minimum_required(VERSION 3.25)
project(lodestone VERSION 0.1.0
  DESCRIPTION "Instant AR relocalization from UWB beacons and magnetic-field maps"
  LANGUAGES C CXX)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(LODESTONE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(LODESTONE_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
option(LODESTONE_TESTS "Build the tests" ON)
# Cross builds (the Pi Zero) carry the portable parts: firmware, protocol, the estimator core.
if(CMAKE_CROSSCOMPILING)
  set(LODESTONE_PORTABLE_ONLY ON)
else()
  set(LODESTONE_PORTABLE_ONLY OFF)
endif()

set(LODESTONE_NANOPB_SRC "" CACHE PATH
  "nanopb runtime sources (Debian source package, unpacked by scripts/debian-source.sh)")

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(Lodestone)

enable_testing()

add_subdirectory(proto)
# Each part owns its folder; the folders below join the build as they arrive (the glob makes a
# newly added part's CMakeLists.txt re-run CMake in an existing build tree).
file(GLOB _lodestone_parts CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/*/CMakeLists.txt
     ${CMAKE_SOURCE_DIR}/test/unit/*/CMakeLists.txt)
foreach(part firmware hw daemon)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
if(LODESTONE_FUZZ)
  add_subdirectory(test/fuzz)
elseif(LODESTONE_TESTS)
  add_subdirectory(test)
endif()
