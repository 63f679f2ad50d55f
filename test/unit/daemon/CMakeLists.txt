# SPDX-License-Identifier: BSD-3-Clause
# daemon/ unit tests, mirroring the source folders. The core's run natively and as ARMv6 code.
foreach(t fixed particle_filter magmap estimator)
  lodestone_cmocka_test(NAME test_daemon_${t} SOURCES core/test_${t}.cpp LIBS lodestone_core
    LABELS daemon)
endforeach()

# The I/O shell: file formats, read back from files the tests write into a temporary folder.
foreach(t magmap_file slam3d)
  lodestone_cmocka_test(NAME test_daemon_io_${t} SOURCES io/test_${t}.cpp LIBS lodestone_io
    LABELS daemon)
endforeach()
