# SPDX-License-Identifier: BSD-3-Clause
# Unit tests mirror the source tree under test/unit/ (firmware/twr -> test/unit/firmware/twr).
add_subdirectory(unit)
add_subdirectory(bench)

if(NOT LODESTONE_PORTABLE_ONLY)
  # Interoperability: Google's protobuf (Python) decodes the golden vectors from the same .proto.
  find_program(LODESTONE_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
  add_test(NAME proto_python_interop
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_proto_interop.py
            --proto-dir ${CMAKE_SOURCE_DIR}/proto --vectors ${CMAKE_SOURCE_DIR}/proto/vectors
            --work ${CMAKE_CURRENT_BINARY_DIR}/python)
  set_tests_properties(proto_python_interop PROPERTIES LABELS "proto;python" TIMEOUT 120)

  # Data tests: the production estimator on the paper's two recordings (../shared/data/slam3d),
  # scored ground-truth-free by the shared leave-one-beacon-out scorer (debiased), and the
  # fixed-point filter against its double reference. The bounds are the project's goals for
  # these sites: LOBO p80 0.188 m in the line-of-sight cafe, 0.421 m in the NLOS office, the
  # hand-held phone inside the 0.7-1.8 m band ≥ 95 % of the time. Fixed vs double: under 3 cm
  # p80 in the cafe; in the office, where two seeds of the fixed filter already differ by
  # several cm, no more than 1.5 times that Monte-Carlo floor (both printed).
  # Not in sanitizer trees: ASan makes the 20 replays about 10 times slower (4 min instead of
  # 15 s on 2 cores), and the unit tests run the same code under it; `make test-eval` runs
  # these in the release tree.
  set(_slam3d_root ${CMAKE_SOURCE_DIR}/../shared/data/slam3d)
  if(TARGET lodestone AND NOT LODESTONE_SANITIZE AND EXISTS ${_slam3d_root}/scott/0/uwb.csv
     AND EXISTS ${_slam3d_root}/cic/0/uwb.csv)
    file(REAL_PATH ${_slam3d_root} _slam3d_root)
    set(_eval ${CMAKE_CURRENT_SOURCE_DIR}/eval)
    set(_eval_out ${CMAKE_CURRENT_BINARY_DIR}/eval)
    foreach(site scott:0.188 cic:0.421)
      string(REPLACE ":" ";" _s ${site})
      list(GET _s 0 _trace)
      list(GET _s 1 _p80)
      add_test(NAME eval_lobo_${_trace}
        COMMAND ${LODESTONE_PYTHON} ${_eval}/lobo_eval.py --bin $<TARGET_FILE:lodestone>
                --out ${_eval_out}/lobo_${_trace} --max-p80 ${_p80} --min-height-share 0.95
                ${_slam3d_root}/${_trace}/0)
    endforeach()
    add_test(NAME eval_scalar_diff_scott
      COMMAND ${LODESTONE_PYTHON} ${_eval}/scalar_diff.py --bin $<TARGET_FILE:lodestone>
              --out ${_eval_out}/scalar_scott --max-p80 0.03 ${_slam3d_root}/scott/0)
    add_test(NAME eval_scalar_diff_cic
      COMMAND ${LODESTONE_PYTHON} ${_eval}/scalar_diff.py --bin $<TARGET_FILE:lodestone>
              --out ${_eval_out}/scalar_cic --seed-floor --seeds 3 --max-ratio 1.5
              ${_slam3d_root}/cic/0)
    # heading 2 s after fresh starts, maps from other data of the same site (the estimator
    # goal: >= 80% within 10°). cic's map from the other half meets it at every seed 1-8
    # (80.6-89.2%, mean 84.9%: see daemon/core/README.md), by 9.2 points at the default seed.
    # The leave-out maps here serve 4 starts each (each map without every one of its starts'
    # ±15 s, and up to 6 s more): a quarter of the map builds, cic/0 97.8% at seed 1.
    add_test(NAME eval_heading_scott
      COMMAND ${LODESTONE_PYTHON} ${_eval}/heading_eval.py --bin $<TARGET_FILE:lodestone>
              --out ${_eval_out}/heading_scott --modes halves,leaveout --leave-out-group 4
              --require halves=0.8 --require leaveout=0.8 ${_slam3d_root}/scott/0)
    add_test(NAME eval_heading_cic
      COMMAND ${LODESTONE_PYTHON} ${_eval}/heading_eval.py --bin $<TARGET_FILE:lodestone>
              --out ${_eval_out}/heading_cic --modes halves,leaveout --leave-out-group 4
              --require halves=0.8 --require leaveout=0.8 ${_slam3d_root}/cic/0)
    # the range-bias profile's contract: it reads the replay summary's log-likelihood line
    # (a change of that line breaks it) and writes its JSON (numbers: daemon/core/README.md)
    add_test(NAME eval_range_bias_profile
      COMMAND ${LODESTONE_PYTHON} ${_eval}/range_bias_profile.py --bin $<TARGET_FILE:lodestone>
              --out ${_eval_out}/range_bias --biases 0.1,0.2,0.3 --seeds 1
              --json ${_eval_out}/range_bias/profile.json ${_slam3d_root}/scott/0)
    set_tests_properties(eval_lobo_scott eval_lobo_cic eval_scalar_diff_scott
      eval_scalar_diff_cic eval_heading_scott eval_heading_cic eval_range_bias_profile
      PROPERTIES LABELS "eval;daemon" TIMEOUT 300)
    # the two long ones first (ctest -j; see test/service/CMakeLists.txt), seconds each took
    set_tests_properties(eval_heading_cic PROPERTIES COST 63)
    set_tests_properties(eval_heading_scott PROPERTIES COST 47)
  endif()
  # the gateway service, end to end (daemon/service, daemon/cli phone, daemon/client)
  add_subdirectory(service)
endif()

# HIL ranging script against the simulated tag: it passes at the true distance, and catches a
# 0.3 m error (the beacons placed farther than the script is told).
if(NOT LODESTONE_PORTABLE_ONLY)
  add_test(NAME hil_ranging_sim COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/hil/ranging.sh --sim
           --distance 3 --seconds 3 --beacons 1,2,3)
  add_test(NAME hil_ranging_sim_catches_a_bias COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/hil/ranging.sh
           --sim --distance 3 --sim-offset 0.3 --seconds 2)
  set_tests_properties(hil_ranging_sim hil_ranging_sim_catches_a_bias PROPERTIES
    LABELS "hil;sim" TIMEOUT 60 ENVIRONMENT "LODESTONE_BIN=${CMAKE_BINARY_DIR}/bin")
  # passes only when a beacon failed for its ~0.3 m bias (not, say, for no ranges at all)
  set_tests_properties(hil_ranging_sim_catches_a_bias PROPERTIES PASS_REGULAR_EXPRESSION
    "\"bias_m\": 0\\.[23][0-9]*, \"std_m\": [0-9.]+, \"rate_hz\": [0-9.]+, \"ok\": false")
endif()

# The committed vectors are exactly what this build generates (natively and on ARMv6).
add_test(NAME proto_vectors_check
  COMMAND lodestone-proto vectors --check ${CMAKE_SOURCE_DIR}/proto/vectors)
set_tests_properties(proto_vectors_check PROPERTIES LABELS "proto" TIMEOUT 60)

# Cross builds: the fixed-point estimator's output is bit-identical to the native build's
# (LODESTONE_NATIVE_LODESTONE: the native lodestone binary; `make test-armv6` passes it).
if(CMAKE_CROSSCOMPILING AND LODESTONE_NATIVE_LODESTONE AND TARGET lodestone)
  set(_slam3d ${CMAKE_SOURCE_DIR}/../shared/data/slam3d/scott/0)
  add_test(NAME estimator_fixed_identical_on_armv6
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/cross/fixed_identical.sh ${LODESTONE_NATIVE_LODESTONE}
            $<TARGET_FILE:lodestone> ${LODESTONE_QEMU_ARM} ${_slam3d}
            ${CMAKE_CURRENT_BINARY_DIR}/cross)
  set_tests_properties(estimator_fixed_identical_on_armv6 PROPERTIES LABELS "daemon;cross"
    TIMEOUT 900 COST 30)
endif()

# End-to-end simulation: the firmware on simulated hardware.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/sim/CMakeLists.txt)
  add_subdirectory(sim)
endif()

# `lodestone eval` end to end, one small seed (the full sweep is `make eval`).
if(TARGET lodestone_eval)
  add_test(NAME eval_cli_smoke
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval/check_eval_cli.py
            --bin $<TARGET_FILE:lodestone> --work ${CMAKE_CURRENT_BINARY_DIR}/eval-cli)
  set_tests_properties(eval_cli_smoke PROPERTIES LABELS "world;python" TIMEOUT 900 COST 13)
endif()
# `make demo` shortened: lodestoned, the phones, the crowd map, a relocalizing phone, the report.
if(TARGET lodestone_eval AND TARGET lodestoned)
  add_test(NAME demo_quick
    COMMAND ${LODESTONE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval/check_demo.py
            --bin $<TARGET_FILE:lodestone> --work ${CMAKE_CURRENT_BINARY_DIR}/demo)
  set_tests_properties(demo_quick PROPERTIES LABELS "world;service;python" TIMEOUT 900 COST 17)
endif()
