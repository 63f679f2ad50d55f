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

# Hardware transports (not yet wired into lodestoned: see daemon/transport/README.md):
# hidapi (HID tag), libusb (phone bridge), SocketCAN ISO-TP (beacon backbone), BLE ATT.
if(NOT LODESTONE_PORTABLE_ONLY)
  find_package(PkgConfig REQUIRED)
  find_package(Threads REQUIRED)
  pkg_check_modules(HIDAPI REQUIRED IMPORTED_TARGET hidapi-hidraw)
  pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
  add_library(lodestone_transport STATIC
    transport/hid.cpp
    transport/usb.cpp
    transport/ffs.cpp
    transport/can.cpp
    transport/ble.cpp)
  target_include_directories(lodestone_transport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(lodestone_transport PUBLIC lodestone_proto lodestone_bt
                        PkgConfig::HIDAPI PkgConfig::LIBUSB Threads::Threads)
  add_executable(lodestone-transport transport/tool/lodestone_transport.cpp)
  target_link_libraries(lodestone-transport PRIVATE lodestone_transport lodestone_app)
  install(TARGETS lodestone-transport)
endif()
