cmake_minimum_required(VERSION 3.25)
project(StyleBridge VERSION 0.1.0 LANGUAGES CXX)

# ---- switches -------------------------------------------------------------------------------
option(SB_WARNINGS_AS_ERRORS "Treat compiler warnings as errors (CI turns this on)" OFF)
set(SB_SANITIZE "" CACHE STRING "Comma-separated sanitizers, e.g. address,undefined")
option(SB_FUZZ "Build libFuzzer harnesses (needs clang)" OFF)
option(SB_BUILD_TESTS "Build the Catch2 test suite" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
    set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(SB_CCACHE ccache)
if(SB_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${SB_CCACHE})
endif()

# ---- fuzz build: only the parsers of untrusted bytes, no LibTorch (see tests/fuzz) -------------
if(SB_FUZZ)
    find_package(OpenSSL 3.0 REQUIRED COMPONENTS Crypto)
    find_package(spdlog REQUIRED)
    find_package(Threads REQUIRED)
    add_subdirectory(tests/fuzz)
    return()
endif()

# ---- dependencies (all Debian 12 packages; see .ci/install) ----------------------------------
find_package(Torch REQUIRED)
# LibTorch's config links libtorch_cpu with --no-as-needed (for CUDA builds whose kernels are
# only reached through static registration). On this CPU build every program that uses LibTorch
# references libtorch_cpu directly, so let the linker drop it from programs that do not: they
# start in milliseconds instead of the ~1.5 s that loading libtorch_cpu takes.
set_target_properties(torch_cpu_library PROPERTIES INTERFACE_LINK_LIBRARIES
    "torch_cpu;$<TARGET_PROPERTY:torch_cpu,INTERFACE_LINK_LIBRARIES>")
find_package(OpenSSL 3.0 REQUIRED COMPONENTS Crypto)
find_package(cppzmq REQUIRED)
find_package(spdlog REQUIRED)
find_package(cereal REQUIRED)
find_package(PNG REQUIRED)
find_package(Threads REQUIRED)

# One place that decides how strict the compiler is with our own code.
function(sb_set_warnings target)
    target_compile_options(${target} PRIVATE
        -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wnon-virtual-dtor -Woverloaded-virtual)
    if(SB_WARNINGS_AS_ERRORS)
        set_target_properties(${target} PROPERTIES COMPILE_WARNING_AS_ERROR ON)
    endif()
endfunction()

# Link only the shared libraries a program really uses (see the LibTorch note above).
add_link_options(LINKER:--as-needed)

if(SB_SANITIZE)
    string(REPLACE "," ";" _sb_sanitizers "${SB_SANITIZE}")
    foreach(_s IN LISTS _sb_sanitizers)
        add_compile_options(-fsanitize=${_s} -fno-omit-frame-pointer)
        add_link_options(-fsanitize=${_s})
    endforeach()
endif()

add_subdirectory(common)
add_subdirectory(site_trainer)
add_subdirectory(coordinator)
add_subdirectory(examples)
if(SB_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()
