# The test suite: Catch2 v2 executables registered with CTest, one per source folder they test.
find_package(Catch2 2 REQUIRED)
include(Catch)

add_library(sb_test_main STATIC test_main.cpp test_support.cpp)
set_source_files_properties(test_main.cpp test_support.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
# Torch-free: a test program of a torch-free library links only that library (TORCH_FREE below).
target_link_libraries(sb_test_main PUBLIC Catch2::Catch2 spdlog::spdlog Threads::Threads)
sb_expose_headers(sb_test_main tests)
target_compile_definitions(sb_test_main PUBLIC
    SB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SB_BINARY_DIR="${PROJECT_BINARY_DIR}"
    SB_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
sb_set_warnings(sb_test_main)

# sb_add_test(<name> SOURCES a.cpp ... [LIBS sb_site ...] [LABELS unit ...] [DEPENDS target ...]
#             [TORCH_FREE])
# One executable; each TEST_CASE becomes a CTest test carrying LABELS. It links sb_common (every
# library of common/) and LIBS, with the precompiled torch header; TORCH_FREE: only LIBS (say
# sb_util), without LibTorch, so it compiles against those libraries' headers alone. DEPENDS names the
# executables a test runs (site_trainer, coordinator, synth_motion), so they are built first.
# No test runs serially: a test waits for conditions, never for time, so it passes beside others.
# TEST_CASE names must not contain ";" or an unmatched "[" or "]" (CMake splits or joins them
# into names that match nothing; such a test fails loudly).
function(sb_add_test name)
    cmake_parse_arguments(T "TORCH_FREE" "" "SOURCES;LIBS;LABELS;DEPENDS" ${ARGN})
    add_executable(${name} ${T_SOURCES})
    target_link_libraries(${name} PRIVATE sb_test_main ${T_LIBS})
    sb_set_warnings(${name})
    if(NOT T_TORCH_FREE)
        target_link_libraries(${name} PRIVATE sb_common)
        sb_use_torch_pch(${name})
    endif()
    if(T_DEPENDS)
        add_dependencies(${name} ${T_DEPENDS})
    endif()
    # Catch's discovery script flattens lists inside PROPERTIES, so the labels travel as one
    # comma-joined label; `ctest -L <regex>` still selects by any of them (ctest -L motion).
    string(REPLACE ";" "," _labels "${T_LABELS}")
    catch_discover_tests(${name}
        WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
        DISCOVERY_TIMEOUT 60
        PROPERTIES LABELS "${_labels}" TIMEOUT 900 ENVIRONMENT "OMP_NUM_THREADS=1"
                   # A TEST_CASE name with ';' is split in two by CTest and each half "passes"
                   # with this message while nothing ran: make that a failure.
                   FAIL_REGULAR_EXPRESSION "No test cases matched"
                   # test::skip (test_skip.h): a test whose data is absent is "skipped".
                   SKIP_REGULAR_EXPRESSION "SB_SKIPPED: ")
endfunction()

# sb_add_test_program(<name> SOURCES a.cpp ... LIBS ...): a program that tests run as a process
# (test::executable finds it in tests/programs/), never installed or shipped with the project.
function(sb_add_test_program name)
    cmake_parse_arguments(P "" "" "SOURCES;LIBS" ${ARGN})
    add_executable(${name} ${P_SOURCES})
    target_link_libraries(${name} PRIVATE ${P_LIBS})
    sb_set_warnings(${name})
    set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY
                                             ${PROJECT_BINARY_DIR}/tests/programs)
endfunction()

# Every folder under tests/ with a CMakeLists.txt is added (tests/ mirrors the source tree). A
# folder shared by several owners (tests/site_trainer, tests/coordinator) may instead hold one
# <topic>.cmake fragment per owner; those are included too.
file(GLOB_RECURSE _sb_test_lists CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
list(FILTER _sb_test_lists EXCLUDE REGEX "/tests/fuzz/")  # the clang fuzz build adds that one
list(SORT _sb_test_lists)
foreach(list_file IN LISTS _sb_test_lists)
    get_filename_component(_dir ${list_file} DIRECTORY)
    file(RELATIVE_PATH _rel ${CMAKE_CURRENT_SOURCE_DIR} ${_dir})
    add_subdirectory(${_rel})
endforeach()
