# protocol: the MAVLink dialect orvs.xml -> C headers with pymavlink's mavgen, at
# build time (generate.py). Target orvs_mavlink (INTERFACE): include dir
# ${ORVS_GEN_DIR}/mavlink, so code includes "orvs/mavlink.h". SYSTEM so the
# project's -Werror flags do not apply to generated code.
set(ORVS_MAVLINK_DIR "${ORVS_GEN_DIR}/mavlink")
set(ORVS_MAVLINK_STAMP "${ORVS_MAVLINK_DIR}/.orvs_gen_stamp")
add_custom_command(
  OUTPUT "${ORVS_MAVLINK_STAMP}"
  COMMAND "${Python3_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/generate.py"
          --lang C --out "${ORVS_MAVLINK_DIR}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/orvs.xml" "${CMAKE_CURRENT_SOURCE_DIR}/generate.py"
  COMMENT "mavgen: orvs.xml -> ${ORVS_MAVLINK_DIR}"
  VERBATIM)
add_custom_target(orvs_mavlink_gen DEPENDS "${ORVS_MAVLINK_STAMP}")

add_library(orvs_mavlink INTERFACE)
target_include_directories(orvs_mavlink SYSTEM INTERFACE "${ORVS_MAVLINK_DIR}")
add_dependencies(orvs_mavlink orvs_mavlink_gen)
