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

# One place that decides how strict the compiler is with our own code.
function(sb_set_warnings target)
    target_compile_options(${target} PRIVATE
        -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wnon-virtual-dtor -Woverloaded-virtual)
    if(SB_WARNINGS_AS_ERRORS)
        set_target_properties(${target} PROPERTIES COMPILE_WARNING_AS_ERROR ON)
    endif()
endfunction()

# sb_expose_headers(<target> <folder> [<header> ...]): the include root of <target>. Sources
# include project headers by their path from the repository root ("common/util/status.h"), but
# no target has the repository root on its include path: each exposes only <folder> (or only the
# listed headers of it) through symbolic links under build/include/<target>/, and sees what its
# PUBLIC dependencies expose. So a header a target may not use is not found at compile time:
# common/util including "common/model/manifest.h" fails with "No such file or directory"
# (tests/layering checks this).
function(sb_expose_headers target folder)
    set(_root ${PROJECT_BINARY_DIR}/include/${target})
    file(REMOVE_RECURSE ${_root})  # removes the links only, never what they point to
    if(ARGN)
        file(MAKE_DIRECTORY ${_root}/${folder})
        foreach(_header IN LISTS ARGN)
            file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${folder}/${_header} ${_root}/${folder}/${_header}
                 SYMBOLIC)
        endforeach()
    else()
        get_filename_component(_parent ${_root}/${folder} DIRECTORY)
        file(MAKE_DIRECTORY ${_parent})
        file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${folder} ${_root}/${folder} SYMBOLIC)
    endif()
    target_include_directories(${target} PUBLIC ${_root})
endfunction()

# The precompiled <torch/torch.h> of sb_torch_pch (common/CMakeLists.txt), for a target that
# uses LibTorch. Torch-free targets do not take it.
function(sb_use_torch_pch target)
    target_precompile_headers(${target} REUSE_FROM sb_torch_pch)
endfunction()

# ---- fuzz build: only the parsers of untrusted bytes and the torch-free libraries they link ----
if(SB_FUZZ)
    if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
        message(FATAL_ERROR "SB_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++")
    endif()
    find_package(OpenSSL 3.0 REQUIRED COMPONENTS Crypto)
    find_package(cppzmq REQUIRED)
    find_package(spdlog REQUIRED)
    find_package(Threads REQUIRED)
    # Coverage and sanitizers on the libraries too, not only on the harnesses.
    add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -g -O1)
    add_link_options(-fsanitize=address,undefined)
    add_subdirectory(common)  # torch-free libraries only (SB_FUZZ)
    add_subdirectory(coordinator/store)  # torch-free: what `audit verify --expect` reads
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

# Link only the shared libraries a program really uses (see the LibTorch note above).
add_link_options(LINKER:--as-needed)

if(SB_SANITIZE)
    string(REPLACE "," ";" _sb_sanitizers "${SB_SANITIZE}")
    foreach(_s IN LISTS _sb_sanitizers)
        add_compile_options(-fsanitize=${_s} -fno-omit-frame-pointer)
        add_link_options(-fsanitize=${_s})
    endforeach()
    # GCC 12's instrumented code trips -Wmaybe-uninitialized where the plain build does not
    # (moving a json::Value in mdp.cpp): a false positive of the instrumentation. The plain
    # build still checks it.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
        add_compile_options(-Wno-maybe-uninitialized)
    endif()
endif()

add_subdirectory(common)
add_subdirectory(site_trainer)
add_subdirectory(coordinator)
add_subdirectory(examples)
if(SB_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()
