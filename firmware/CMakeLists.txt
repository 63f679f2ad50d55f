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
  app/node.c)
target_include_directories(lodestone_node PUBLIC app)
target_link_libraries(lodestone_node PUBLIC lodestone_dw1000 lodestone_twr lodestone_proto)
