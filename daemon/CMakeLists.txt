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
lodestone_hot(lodestone_core)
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
target_link_libraries(lodestone PRIVATE lodestone_io lodestone_session)
if(TARGET lodestone_eval)
  target_link_libraries(lodestone PRIVATE lodestone_eval)
  target_compile_definitions(lodestone PRIVATE LODESTONE_HAVE_EVAL
    LODESTONE_PLOT_SCRIPT_SRC="${CMAKE_CURRENT_SOURCE_DIR}/eval/plots.py"
    LODESTONE_PLOT_SCRIPT_DATA="${CMAKE_INSTALL_FULL_DATADIR}/lodestone/plots.py")
endif()
install(TARGETS lodestone)

# Hardware transports (lodestoned reads HID tags, bridges USB phones and
# runs the CAN gateway through these: see daemon/transport/README.md):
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

# The session logic every path shares (daemon workers, replay of recordings, replay):
# pure, portable (ARMv6 too), on top of the estimator and the wire protocol.
add_library(lodestone_session STATIC
  session/wire.cpp
  session/clock_align.cpp
  session/session_core.cpp
  session/link.cpp
  session/content_book.cpp
  session/crowd_map.cpp
  session/map_sync.cpp
  session/recording.cpp
  sim/scenario.cpp)
target_link_libraries(lodestone_session PUBLIC lodestone_core lodestone_proto)
target_compile_options(lodestone_session PRIVATE -Wshadow -Wconversion -Wno-sign-conversion)

# The service: store, daemon, client library, and the CLI commands that need them. Not in
# cross (ARMv6) builds: they need SQLite, libmosquitto and OpenSSL.
if(NOT LODESTONE_PORTABLE_ONLY)
  find_package(SQLite3 REQUIRED)
  find_package(OpenSSL REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(MOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)
  find_package(Threads REQUIRED)

  add_library(lodestone_store STATIC store/store.cpp)
  target_link_libraries(lodestone_store PUBLIC lodestone_session SQLite::SQLite3 OpenSSL::Crypto)
endif()

if(NOT LODESTONE_PORTABLE_ONLY)
  add_library(lodestone_service STATIC
    service/config.cpp
    service/log.cpp
    service/store_writer.cpp
    service/map_service.cpp
    service/worker.cpp
    service/mqtt.cpp
    service/tls.cpp
    service/server.cpp
    service/hw_links.cpp)
  target_link_libraries(lodestone_service PUBLIC lodestone_store lodestone_io lodestone_transport
                        OpenSSL::SSL
                        PkgConfig::MOSQUITTO Threads::Threads)

  add_executable(lodestoned app/lodestoned.cpp cli/args.cpp)
  target_link_libraries(lodestoned PRIVATE lodestone_service)
  install(TARGETS lodestoned)
endif()

if(NOT LODESTONE_PORTABLE_ONLY)
  # liblodestone-client: the C library an app links (shared, only lsc_* exported), and the same
  # code static for the `lodestone phone` simulator.
  set(_client_flags -Wconversion -Wsign-conversion -Wshadow -Wstrict-prototypes
                    -Wmissing-prototypes)
  add_library(lodestone-client SHARED client/lodestone_client.c)
  target_include_directories(lodestone-client PUBLIC client)
  target_link_libraries(lodestone-client PRIVATE lodestone_proto OpenSSL::SSL m)
  target_compile_options(lodestone-client PRIVATE ${_client_flags})
  target_link_options(lodestone-client PRIVATE
                      -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/client/exports.map)
  set_target_properties(lodestone-client PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION 0
                        PUBLIC_HEADER client/lodestone_client.h)
  add_library(lodestone_client_static STATIC client/lodestone_client.c)
  target_include_directories(lodestone_client_static PUBLIC client)
  target_link_libraries(lodestone_client_static PUBLIC lodestone_proto OpenSSL::SSL m)
  target_compile_options(lodestone_client_static PRIVATE ${_client_flags})
  file(RELATIVE_PATH LODESTONE_PC_TO_PREFIX /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
  configure_file(client/lodestone-client.pc.in ${CMAKE_CURRENT_BINARY_DIR}/lodestone-client.pc
                 @ONLY)
  install(TARGETS lodestone-client
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          PUBLIC_HEADER DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/lodestone)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/lodestone-client.pc
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
endif()

if(NOT LODESTONE_PORTABLE_ONLY)
  # The web console (`lodestone console`): the page compiled in, served from what the broker
  # carries.
  add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/console_page.cpp
    COMMAND ${CMAKE_COMMAND} -DIN=${CMAKE_CURRENT_SOURCE_DIR}/console/console.html
            -DOUT=${CMAKE_CURRENT_BINARY_DIR}/console_page.cpp
            -P ${CMAKE_CURRENT_SOURCE_DIR}/console/embed.cmake
    DEPENDS console/console.html console/embed.cmake
    COMMENT "Embedding the web console page")
  add_library(lodestone_console_model STATIC console/model.cpp
              ${CMAKE_CURRENT_BINARY_DIR}/console_page.cpp)
  target_link_libraries(lodestone_console_model PUBLIC lodestone_session)
  target_compile_options(lodestone_console_model PRIVATE -Wshadow -Wconversion
                         -Wno-sign-conversion)
  add_library(lodestone_console STATIC console/console.cpp)
  target_link_libraries(lodestone_console PUBLIC lodestone_console_model lodestone_service
                        lodestone_client_static)
  target_compile_options(lodestone_console PRIVATE -Wshadow -Wconversion -Wno-sign-conversion)

  # the service's commands of the `lodestone` tool
  target_sources(lodestone PRIVATE cli/cmd_device.cpp cli/cmd_phone.cpp cli/cmd_recording.cpp
                 cli/cmd_console.cpp)
  target_link_libraries(lodestone PRIVATE lodestone_store lodestone_client_static lodestone_transport
                        lodestone_console)
  target_compile_definitions(lodestone PRIVATE LODESTONE_HAVE_STORE=1)
endif()
