# SPDX-License-Identifier: BSD-3-Clause
# The virtual hardware: register-level DW1000, radio channel, scheduler, simulated hosts.

add_library(lodestone_sim STATIC
  sim/sim_sched.c
  sim/dw1000_model.c
  sim/sim_channel.c
  sim/sim_hal.c)
target_include_directories(lodestone_sim PUBLIC sim)
target_link_libraries(lodestone_sim PUBLIC lodestone_dw1000 lodestone_twr m)

# `lodestone-sim ranging`: the firmware (lodestone_node) on simulated chips and hosts.
add_library(lodestone_sim_ranging STATIC sim/sim_ranging.c)
target_link_libraries(lodestone_sim_ranging PUBLIC lodestone_sim lodestone_node)

add_executable(lodestone-sim sim/lodestone_sim.c)
target_link_libraries(lodestone-sim PRIVATE lodestone_sim_ranging lodestone_app)
install(TARGETS lodestone-sim)

# Board files for deployment (see hw/README.md): sample configurations, systemd units, udev.
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone/hw)
install(DIRECTORY config systemd udev usb DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone/hw
        USE_SOURCE_PERMISSIONS)
