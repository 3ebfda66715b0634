# Cross toolchain for the STM32F407 (Cortex-M4F, hard-float ABI, newlib-nano).
# Used as -DCMAKE_TOOLCHAIN_FILE=orvs_fw/ports/stm32f4/toolchain-arm-none-eabi.cmake.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_ASM_COMPILER arm-none-eabi-gcc)
set(CMAKE_OBJCOPY arm-none-eabi-objcopy CACHE FILEPATH "objcopy")
set(CMAKE_SIZE arm-none-eabi-size CACHE FILEPATH "size")
set(CMAKE_OBJDUMP arm-none-eabi-objdump CACHE FILEPATH "objdump")
# Compiler checks link a test program; a static library avoids needing a linker script there.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(ORVS_ARM_FLAGS "-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16")
# -fstack-usage writes a .su file per object (the stack report's input); sections per
# function/datum so --gc-sections drops what the image does not call.
set(CMAKE_C_FLAGS_INIT "${ORVS_ARM_FLAGS} -ffunction-sections -fdata-sections -fstack-usage -fno-common")
set(CMAKE_ASM_FLAGS_INIT "${ORVS_ARM_FLAGS}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${ORVS_ARM_FLAGS} --specs=nano.specs --specs=nosys.specs -Wl,--gc-sections")

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
