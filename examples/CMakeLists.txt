# Thin programs over the libraries: the synthetic data generator, the evaluation harness, the
# renderer. Each subfolder with a CMakeLists.txt is added.
file(GLOB _sb_example_dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir IN LISTS _sb_example_dirs)
    if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
        add_subdirectory(${dir})
    endif()
endforeach()
