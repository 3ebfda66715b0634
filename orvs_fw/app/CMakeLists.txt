# app: the portable MAVLink service (orvs_app, static): measurement output,
# HEARTBEAT / ORVS_STATUS, parameters, calibration table upload and readback.
# Used by ports/host and ports/stm32f4; the fuzz target for its MAVLink input
# is built by ports/host (fuzz_mavlink).
add_library(orvs_app STATIC src/app.c)
target_include_directories(orvs_app PUBLIC include)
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
