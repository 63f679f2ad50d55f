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
# zig builds musl, compiler-rt and libc++ on the first link that needs them, and again for every
# other kind of link: another optimization mode (no -O: Debug), dynamic, or LTO, which zig
# turns on for a release build that compiles and links in one command. Each costs 1-3 minutes
# on 2 cores, in every fresh tree. CMake identifies the compiler with just such a command and
# these flags alone, so they say what every link here is: -O3, static, no LTO. Without them that
# one check built a second runtime that nothing links (a Debug one; with -O3 alone, an LTO one).
# They change no object: -static and -fno-lto do nothing to a -c compile, and -O3 is Release's.
set(CMAKE_C_FLAGS_INIT "${_lodestone_target} -O3 -static -fno-lto")
set(CMAKE_CXX_FLAGS_INIT "${_lodestone_target} -O3 -static -fno-lto")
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
