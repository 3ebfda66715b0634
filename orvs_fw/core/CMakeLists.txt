# core: the portable measurement core (orvs_core, static, C11, no heap, float):
# plans, estimators, stage selection, ratio, calibration table, status.
# Public include dir core/include plus ${ORVS_GEN_DIR} for the generated
# orvs_board.h (from hardware/frontend.toml, the one source of board numbers).
set(ORVS_BOARD_H "${ORVS_GEN_DIR}/orvs_board.h")
set(ORVS_FRONTEND_TOML "${ORVS_REPO_ROOT}/hardware/frontend.toml")
add_custom_command(
  OUTPUT "${ORVS_BOARD_H}"
  COMMAND "${Python3_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/gen_board_header.py"
          "${ORVS_FRONTEND_TOML}" "${ORVS_BOARD_H}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/gen_board_header.py" "${ORVS_FRONTEND_TOML}"
  COMMENT "orvs_board.h from hardware/frontend.toml"
  VERBATIM)
add_custom_target(orvs_board_h DEPENDS "${ORVS_BOARD_H}")

add_library(orvs_core STATIC
  src/config.c    # defaults from the board, range check
  src/plan.c      # thesis and simultaneous acquisition plans
  src/stage.c     # saturation test, per-axis stage choice
  src/framescan.c # one pass: per-channel statistics of a frame (stage, plan, estimators)
  src/fmath.c     # own sin, cos, tan, atan, exp: the same bits on the MCU and the host
  src/harmfit.c   # harmonic least-squares fit of a channel pair (lock-in and search)
  src/demod.c     # rectified and lock-in estimators, per-window noise
  src/freq.c      # beacon frequency search (acquisition)
  src/multifit.c  # several beacons: joint harmonic fit per channel pair
  src/ratio.c     # Xm, nominal lens model, sigma propagation
  src/crc32.c     # CRC-32 of the table format
  src/caltable.c  # table validation and O(1) bilinear lookup
  src/measure.c   # frame -> measurement pipeline, averaging, status
  src/measure_beacons.c # several beacons through the loop: per-beacon tracking, status
  src/los.c       # sensor direction -> LANDING_TARGET through the mounting
  "${ORVS_BOARD_H}")
add_dependencies(orvs_core orvs_board_h)
target_include_directories(orvs_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include" "${ORVS_GEN_DIR}")
target_link_libraries(orvs_core PRIVATE orvs_warnings PUBLIC m)
if(CMAKE_CROSSCOMPILING)
  # The M4 image is MinSizeRel (-Os), but the core is its hot path: -O2 (loop
  # unrolling, inlined kernels) runs a measurement in fewer instructions
  # (`orvs fw bench`) for a few KB of flash, well inside the budget.
  target_compile_options(orvs_core PRIVATE -O2)
endif()
if(ORVS_FUZZ)
  # Coverage instrumentation for the fuzzers that link the core; -O1 as libFuzzer
  # advises (a Debug -O0 core runs the fuzzers several times slower).
  target_compile_options(orvs_core PRIVATE -fsanitize=fuzzer-no-link,address,undefined -O1)
endif()
