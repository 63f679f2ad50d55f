# SPDX-License-Identifier: BSD-3-Clause
# Firmware: the pure ranging core, the DW1000 driver, the Linux HAL and the two programs.
# Everything here is portable and builds for the Pi Zero (ARMv6) too.

# Timestamp math, frames, bias table, DS-TWR state machine: no I/O, no clock.
add_library(lodestone_twr STATIC
  twr/twr_time.c
  twr/twr_frame.c
  twr/twr_bias.c
  twr/twr.c)
target_include_directories(lodestone_twr PUBLIC twr)
target_link_libraries(lodestone_twr PUBLIC m)
lodestone_core(lodestone_twr)

# The DW1000 driver and the register table it shares with the simulated chip.
add_library(lodestone_dw1000 STATIC
  dw1000/dw1000_regs.c
  dw1000/dw1000_tune.c
  dw1000/dw1000.c)
target_include_directories(lodestone_dw1000 PUBLIC dw1000)
target_link_libraries(lodestone_dw1000 PUBLIC lodestone_twr m)
lodestone_core(lodestone_dw1000)

# The node: driver + core + relay joined; the programs' heart and the simulator's firmware.
add_library(lodestone_node STATIC
  app/config.c
  app/log.c
  app/relay.c
  app/node.c)
target_include_directories(lodestone_node PUBLIC app)
target_link_libraries(lodestone_node PUBLIC lodestone_dw1000 lodestone_twr lodestone_proto)

# Linux HAL: spidev + libgpiod v2. Natively from Debian's libgpiod-dev (bookworm-backports on
# Debian 12); for ARMv6 from the static build of scripts/armv6-libgpiod.sh in the sysroot.
if(CMAKE_CROSSCOMPILING)
  if(NOT LODESTONE_GPIOD_ROOT)
    set(LODESTONE_GPIOD_ROOT ${LODESTONE_CMOCKA_ROOT})
  endif()
  find_library(GPIOD_LIB NAMES libgpiod.a gpiod PATHS ${LODESTONE_GPIOD_ROOT}/lib NO_DEFAULT_PATH
               REQUIRED)
  add_library(lodestone::gpiod STATIC IMPORTED GLOBAL)
  set_target_properties(lodestone::gpiod PROPERTIES IMPORTED_LOCATION ${GPIOD_LIB}
                        INTERFACE_INCLUDE_DIRECTORIES ${LODESTONE_GPIOD_ROOT}/include)
else()
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET GLOBAL libgpiod>=2)
  add_library(lodestone::gpiod ALIAS PkgConfig::GPIOD)
endif()

add_library(lodestone_hal_linux STATIC hal/linux/hal_linux.c)
target_include_directories(lodestone_hal_linux PUBLIC hal/linux)
target_link_libraries(lodestone_hal_linux PUBLIC lodestone_dw1000 lodestone::gpiod)

# BLE: the GATT server as a pure ATT state machine, and the kernel's Bluetooth sockets
# (management and L2CAP ATT) it runs on. The daemon's BLE central uses bt_link too.
add_library(lodestone_gatt STATIC ble/gatt_server.c)
target_include_directories(lodestone_gatt PUBLIC ble)
target_link_libraries(lodestone_gatt PUBLIC lodestone_proto)
lodestone_core(lodestone_gatt)
add_library(lodestone_bt STATIC ble/bt_link.c)
target_include_directories(lodestone_bt PUBLIC ble)
target_link_libraries(lodestone_bt PUBLIC lodestone_proto)
set_target_properties(lodestone_bt PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The programs' shell: relays (socket, USB HID gadget, BLE GATT), the CAN backbone, systemd
# notification, the event loop.
add_library(lodestone_app STATIC
  app/relay_socket.c
  app/relay_hid.c
  app/relay_ble.c
  app/relay_any.c
  app/can_backbone.c
  app/sdnotify.c
  app/app_main.c)
target_include_directories(lodestone_app PUBLIC app)
target_link_libraries(lodestone_app PUBLIC lodestone_node lodestone_hal_linux lodestone_gatt
                      lodestone_bt)

add_executable(lodestone-beacon app/beacon_main.c)
target_link_libraries(lodestone-beacon PRIVATE lodestone_app)
add_executable(lodestone-tag app/tag_main.c)
target_link_libraries(lodestone-tag PRIVATE lodestone_app)
install(TARGETS lodestone-beacon lodestone-tag)
