# SPDX-License-Identifier: BSD-3-Clause
# CMake toolchain: static ARMv6 (ARM1176JZF-S, Raspberry Pi Zero / Zero W) binaries with zig cc.
# LODESTONE_ZIG_BIN is the directory holding the wrappers written by scripts/zig-toolchain.sh.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR armv6)

if(NOT LODESTONE_ZIG_BIN)
  set(LODESTONE_ZIG_BIN "$ENV{LODESTONE_ZIG_BIN}")
endif()
if(NOT LODESTONE_ZIG_BIN)
  message(FATAL_ERROR "armv6-zig.cmake: set LODESTONE_ZIG_BIN (see scripts/zig-toolchain.sh)")
endif()
# try_compile projects need it too
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES LODESTONE_ZIG_BIN LODESTONE_QEMU_ARM)

set(CMAKE_C_COMPILER "${LODESTONE_ZIG_BIN}/zig-cc")
set(CMAKE_CXX_COMPILER "${LODESTONE_ZIG_BIN}/zig-c++")
set(CMAKE_AR "${LODESTONE_ZIG_BIN}/zig-ar" CACHE FILEPATH "" FORCE)
set(CMAKE_RANLIB "${LODESTONE_ZIG_BIN}/zig-ranlib" CACHE FILEPATH "" FORCE)

set(_lodestone_target "-target arm-linux-musleabihf -mcpu=arm1176jzf_s")
set(CMAKE_C_FLAGS_INIT "${_lodestone_target}")
set(CMAKE_CXX_FLAGS_INIT "${_lodestone_target}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${_lodestone_target} -static")

# Tests built here run on this machine under qemu user mode, emulating the Pi Zero's CPU.
if(NOT LODESTONE_QEMU_ARM)
  set(LODESTONE_QEMU_ARM qemu-arm)
endif()
set(CMAKE_CROSSCOMPILING_EMULATOR "${LODESTONE_QEMU_ARM};-cpu;arm1176")

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
