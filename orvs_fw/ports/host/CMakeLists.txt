# ports/host: the firmware as a Linux program (orvs_host) and the libFuzzer targets
# for its inputs: fuzz_window (the .orvw window reader) and fuzz_mavlink (the app's
# MAVLink input: parameters, table upload/readback). Fuzzers build with ORVS_FUZZ=ON
# and clang (-fsanitize=fuzzer,address,undefined).
add_library(orvs_window_reader STATIC src/window_reader.c)
target_include_directories(orvs_window_reader PUBLIC src)
target_link_libraries(orvs_window_reader PUBLIC orvs_core PRIVATE orvs_warnings)

add_executable(orvs_host src/main.c)
target_link_libraries(orvs_host PRIVATE orvs_app orvs_window_reader orvs_warnings)

if(ORVS_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "ORVS_FUZZ needs clang (CC=clang)")
  endif()
  # Coverage and sanitizers in the code under test (the core does the same for
  # itself); orvs_host then needs the sanitizer runtimes too.
  target_compile_options(orvs_window_reader PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
  target_link_options(orvs_host PRIVATE -fsanitize=address,undefined)
  foreach(name fuzz_window fuzz_mavlink)
    add_executable(${name} fuzz/${name}.c)
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${name} PRIVATE orvs_app orvs_window_reader orvs_warnings)
  endforeach()
endif()

if(NOT ORVS_FUZZ)
  add_executable(test_window_reader tests/test_window_reader.c)
  target_link_libraries(test_window_reader PRIVATE orvs_window_reader orvs_warnings)
  add_test(NAME host_window_reader COMMAND test_window_reader)
  set_tests_properties(host_window_reader PROPERTIES TIMEOUT 30)
endif()
