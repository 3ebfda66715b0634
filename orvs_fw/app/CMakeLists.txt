# app: the portable MAVLink service (orvs_app, static): measurement output,
# HEARTBEAT / ORVS_STATUS, parameters, calibration table upload and readback.
# Used by ports/host and ports/stm32f4; the fuzz target for its MAVLink input
# is built by ports/host (fuzz_mavlink).
# orvs_app_plan.h: the board's beacon frequency plan (hardware/frontend.toml
# [beacon_plans], read by orvs.config.beacon_plan) for the ORVS_BCNk_HZ defaults.
set(ORVS_APP_PLAN_H "${ORVS_GEN_DIR}/orvs_app_plan.h")
add_custom_command(
  OUTPUT "${ORVS_APP_PLAN_H}"
  COMMAND "${CMAKE_COMMAND}" -E env "PYTHONPATH=${ORVS_REPO_ROOT}"
          "${Python3_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/gen_beacon_plan.py"
          "${ORVS_REPO_ROOT}/hardware/frontend.toml" "${ORVS_APP_PLAN_H}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/gen_beacon_plan.py" "${ORVS_REPO_ROOT}/hardware/frontend.toml"
          "${ORVS_REPO_ROOT}/orvs/config.py"
  COMMENT "orvs_app_plan.h from hardware/frontend.toml [beacon_plans]"
  VERBATIM)
add_custom_target(orvs_app_plan_h DEPENDS "${ORVS_APP_PLAN_H}")

add_library(orvs_app STATIC src/app.c "${ORVS_APP_PLAN_H}")
add_dependencies(orvs_app orvs_app_plan_h)
target_include_directories(orvs_app PUBLIC include PRIVATE "${ORVS_GEN_DIR}")
target_link_libraries(orvs_app PUBLIC orvs_core orvs_mavlink PRIVATE orvs_warnings)

# Each of the app's two table buffers (active + upload) holds this many bytes. The MCU
# has 192 KB of RAM, so the cross build takes tables up to 45 x 45 nodes (16252 bytes).
if(CMAKE_CROSSCOMPILING)
  set(ORVS_APP_TABLE_CAP 16384 CACHE STRING "bytes per calibration-table buffer in orvs_app_t")
  target_compile_definitions(orvs_app PUBLIC ORVS_APP_TABLE_CAP=${ORVS_APP_TABLE_CAP})
endif()

if(ORVS_FUZZ)
  # Coverage for fuzz_mavlink (ports/host), as the core does for itself.
  target_compile_options(orvs_app PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
endif()
