# SPDX-License-Identifier: BSD-3-Clause
# Benchmarks: built with the tree, run by `make bench` (scripts/bench.sh), never by ctest.
add_executable(bench_proto bench_proto.c)
target_link_libraries(bench_proto PRIVATE lodestone_vectors)
set_target_properties(bench_proto PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench-bin)

# The particle filter, fixed against double (the estimator core only: no I/O).
if(TARGET lodestone_core)
  add_executable(bench_pf bench_pf.cpp)
  target_link_libraries(bench_pf PRIVATE lodestone_core)
  set_target_properties(bench_pf PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench-bin)
endif()
