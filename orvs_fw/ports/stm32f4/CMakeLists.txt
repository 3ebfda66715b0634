# ports/stm32f4: the bare-metal image for the STM32F4DISCOVERY (orvs_fw.elf) and
# its QEMU twin (orvs_fw_qemu.elf: netduinoplus2, ADC replaced by replayed windows
# linked into flash). Both link orvs_core + orvs_app with the orvs_warnings flags.
# Post-build: .bin/.hex, size and stack reports, and the budget check (fails the
# build when over). See README.md.
enable_language(ASM)

# Budgets (README "Budgets"): flash and RAM of the board image, worst-case stack.
set(ORVS_FLASH_BUDGET_KIB 128 CACHE STRING "flash budget of orvs_fw.elf [KiB] (896 KiB available)")
set(ORVS_RAM_BUDGET_KIB 96 CACHE STRING "RAM budget incl. stack block [KiB] (128 KiB SRAM)")
set(ORVS_STACK_BUDGET 6144 CACHE STRING "worst-case stack [bytes] (8 KiB block reserved)")
set(ORVS_QEMU_WINDOWS "" CACHE STRING ".orvw window file(s), ;-separated, replayed by orvs_fw_qemu.elf (set K with -append windows=K)")
set(ORVS_QEMU_TABLE "" CACHE FILEPATH "calibration table linked into the QEMU image's table sector")
set(ORVS_QEMU_FLASH_BUDGET_KIB 880 CACHE STRING "flash budget of the QEMU image, replay data included")

set(ORVS_LD "${CMAKE_CURRENT_SOURCE_DIR}/stm32f407.ld")
# Drivers shared by both images (compiled once); main.c and fault.c differ by
# ORVS_QEMU (semihosting exit), the ADC source by file.
add_library(orvs_port_drivers OBJECT
  src/startup.c src/clock.c src/timebase.c src/board.c src/usart.c src/flash_table.c
  src/iwdg.c src/loop_budget.c src/acq.c)
target_include_directories(orvs_port_drivers PRIVATE src)
target_link_libraries(orvs_port_drivers PRIVATE orvs_app orvs_core orvs_warnings)
set(ORVS_PORT_SRC src/fault.c src/main.c)

function(orvs_firmware name)
  cmake_parse_arguments(F "" "FLASH_KIB" "SOURCES;DEFS" ${ARGN})
  add_executable(${name} ${ORVS_PORT_SRC} ${F_SOURCES} $<TARGET_OBJECTS:orvs_port_drivers>)
  set_target_properties(${name} PROPERTIES SUFFIX ".elf")
  target_include_directories(${name} PRIVATE src)
  target_compile_definitions(${name} PRIVATE ${F_DEFS})
  target_link_libraries(${name} PRIVATE orvs_app orvs_core orvs_warnings m)
  target_link_options(${name} PRIVATE -T${ORVS_LD} -Wl,-Map=$<TARGET_FILE_DIR:${name}>/${name}.map
                      -Wl,--print-memory-usage)
  set_target_properties(${name} PROPERTIES LINK_DEPENDS ${ORVS_LD})
  add_custom_command(TARGET ${name} POST_BUILD
    COMMAND ${CMAKE_OBJCOPY} -O binary --remove-section=.caltable $<TARGET_FILE:${name}>
            $<TARGET_FILE_DIR:${name}>/${name}.bin
    COMMAND ${CMAKE_OBJCOPY} -O ihex --remove-section=.caltable $<TARGET_FILE:${name}>
            $<TARGET_FILE_DIR:${name}>/${name}.hex
    COMMAND "${Python3_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/budget.py"
            --elf $<TARGET_FILE:${name}>
            --su-dir "${CMAKE_CURRENT_BINARY_DIR}/CMakeFiles/${name}.dir"
            --su-dir "${CMAKE_CURRENT_BINARY_DIR}/CMakeFiles/orvs_port_drivers.dir"
            --su-dir "${CMAKE_BINARY_DIR}/core/CMakeFiles/orvs_core.dir"
            --su-dir "${CMAKE_BINARY_DIR}/app/CMakeFiles/orvs_app.dir"
            --flash-kib ${F_FLASH_KIB} --ram-kib ${ORVS_RAM_BUDGET_KIB}
            --stack-bytes ${ORVS_STACK_BUDGET} --report-dir $<TARGET_FILE_DIR:${name}>
            --size-tool ${CMAKE_SIZE} --objdump ${CMAKE_OBJDUMP}
    COMMENT "${name}: .bin/.hex, size and stack reports, budget check"
    VERBATIM)
endfunction()

orvs_firmware(orvs_fw SOURCES src/adc_spi.c FLASH_KIB ${ORVS_FLASH_BUDGET_KIB})

# QEMU twin: replay data generated from the window file at build time.
set(ORVS_REPLAY_C "${ORVS_GEN_DIR}/stm32f4/replay_data.c")
set(_replay_args --out "${ORVS_REPLAY_C}")
set(_replay_deps "${CMAKE_CURRENT_SOURCE_DIR}/gen_replay.py")
foreach(w IN LISTS ORVS_QEMU_WINDOWS)
  list(APPEND _replay_args --windows "${w}")
  list(APPEND _replay_deps "${w}")
endforeach()
if(ORVS_QEMU_TABLE)
  list(APPEND _replay_args --table "${ORVS_QEMU_TABLE}")
  list(APPEND _replay_deps "${ORVS_QEMU_TABLE}")
endif()
add_custom_command(OUTPUT "${ORVS_REPLAY_C}"
  COMMAND ${CMAKE_COMMAND} -E make_directory "${ORVS_GEN_DIR}/stm32f4"
  COMMAND "${Python3_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/gen_replay.py" ${_replay_args}
  DEPENDS ${_replay_deps}
  COMMENT "replay data for orvs_fw_qemu.elf"
  VERBATIM)
orvs_firmware(orvs_fw_qemu SOURCES src/adc_replay.c src/semihost.c "${ORVS_REPLAY_C}"
              DEFS ORVS_QEMU=1 FLASH_KIB ${ORVS_QEMU_FLASH_BUDGET_KIB})

# The core + app as linked into the image, without hardware: run in an emulator by
# `orvs fw bench` (orvs/fwtool/armcount.py) to count their ARM instructions.
add_executable(orvs_core_bench src/bench_main.c)
set_target_properties(orvs_core_bench PROPERTIES SUFFIX ".elf" LINK_DEPENDS ${ORVS_LD})
target_include_directories(orvs_core_bench PRIVATE src)
target_link_libraries(orvs_core_bench PRIVATE orvs_app orvs_core orvs_warnings m)
target_link_options(orvs_core_bench PRIVATE -T${ORVS_LD} -nostartfiles
                    -Wl,--entry=orvs_bench_iteration -Wl,-u,orvs_bench_init -Wl,-u,g_bench_frame
                    -Wl,-u,orvs_bench_multi -Wl,-u,g_bench_freqs
                    -Wl,-u,orvs_bench_beacons_init -Wl,-u,orvs_bench_beacons_iteration)
