# SPDX-License-Identifier: BSD-3-Clause
# The virtual hardware: register-level DW1000, radio channel, scheduler, simulated hosts.

add_library(lodestone_sim STATIC
  sim/sim_sched.c
  sim/dw1000_model.c
  sim/sim_channel.c
  sim/sim_hal.c)
target_include_directories(lodestone_sim PUBLIC sim)
target_link_libraries(lodestone_sim PUBLIC lodestone_dw1000 lodestone_twr m)

# The firmware (lodestone_node) on a simulated chip and host; `lodestone-sim ranging` on top.
add_library(lodestone_sim_node STATIC sim/sim_node.c)
target_link_libraries(lodestone_sim_node PUBLIC lodestone_sim lodestone_node)
add_library(lodestone_sim_ranging STATIC sim/sim_ranging.c)
target_link_libraries(lodestone_sim_ranging PUBLIC lodestone_sim_node)

add_executable(lodestone-sim sim/lodestone_sim.c)
target_link_libraries(lodestone-sim PRIVATE lodestone_sim_ranging lodestone_app)
install(TARGETS lodestone-sim)

# Board files for deployment (see hw/README.md): sample configurations, systemd units, udev.
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone/hw)
install(DIRECTORY config systemd udev usb DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone/hw
        USE_SOURCE_PERMISSIONS)

if(NOT LODESTONE_PORTABLE_ONLY)
  # The world model (hw/sim/world): scenarios, floor plans, the magnetic field, walkers, phones'
  # sensors, measurement-level and radio-level UWB. C++; the radio level drives the C simulator.
  add_library(lodestone_world STATIC
    sim/world/scenario.cpp
    sim/world/site.cpp
    sim/world/field.cpp
    sim/world/walker.cpp
    sim/world/phone.cpp
    sim/world/range_model.cpp
    sim/world/world.cpp
    sim/world/radio.cpp
    sim/world/stream.cpp)
  target_include_directories(lodestone_world PUBLIC sim/world)
  target_link_libraries(lodestone_world PUBLIC lodestone_sim_node)
  target_compile_options(lodestone_world PRIVATE -Wshadow)
  lodestone_hot(lodestone_world)
  # the firmware's C headers name functions after their structs, which C++ calls shadowing
  set_source_files_properties(sim/world/radio.cpp PROPERTIES COMPILE_OPTIONS -Wno-shadow)
  target_compile_definitions(lodestone_world PRIVATE
    LODESTONE_SCENARIO_SRC_DIR="${CMAKE_CURRENT_SOURCE_DIR}/sim/world/scenarios"
    LODESTONE_SCENARIO_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/lodestone/scenarios")
  add_executable(lodestone-world sim/world/tool.cpp)
  target_link_libraries(lodestone-world PRIVATE lodestone_world)
  install(TARGETS lodestone-world)
  install(DIRECTORY sim/world/scenarios/ DESTINATION ${CMAKE_INSTALL_DATADIR}/lodestone/scenarios
    FILES_MATCHING PATTERN "*.scn")
endif()
