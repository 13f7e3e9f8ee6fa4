# sb_viewer: the browser pages of `render html` (the motion page: src/motion_page.js with
# three.js, bundled by esbuild) and `render audit` (the auditor's page: src/audit_page.js, no
# library). three.js and esbuild come from the npm registry into examples/viewer/node_modules
# (.ci/install runs `npm ci` here); the pages' files are embedded into the library at build time
# (embed_assets.cmake), so the program needs nothing at run time and the pages fetch nothing.
set(_src ${CMAKE_CURRENT_SOURCE_DIR}/src)
set(_modules ${CMAKE_CURRENT_SOURCE_DIR}/node_modules)
set(_bundle NONE)
find_program(SB_NODE node)
if(SB_NODE AND EXISTS ${_modules}/.bin/esbuild AND EXISTS ${_modules}/three/package.json)
    set(_bundle ${CMAKE_CURRENT_BINARY_DIR}/motion_page.bundle.js)
    add_custom_command(
        OUTPUT ${_bundle}
        COMMAND ${_modules}/.bin/esbuild ${_src}/motion_page.js --bundle --minify --format=iife
                --target=es2020 --legal-comments=eof --log-level=warning --outfile=${_bundle}
        DEPENDS ${_src}/motion_page.js ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
                ${_modules}/three/package.json
        WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
        COMMENT "Bundling the motion page's script with three.js (esbuild)"
        VERBATIM)
else()
    message(STATUS "viewer: no three.js and esbuild in examples/viewer/node_modules (run "
                   ".ci/install): `render html` will say so; `render audit` works")
endif()

set(_names motion_page_template motion_page_script audit_page_template audit_page_script
    page_style)
set(_files ${_src}/motion_page.html ${_bundle} ${_src}/audit_page.html ${_src}/audit_page.js
    ${_src}/pages.css)
list(JOIN _names "," _names_arg)
list(JOIN _files "," _files_arg)
set(_inputs ${_files})
list(REMOVE_ITEM _inputs NONE)
add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/page_assets.cpp
    COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/page_assets.cpp
            -DNAMES=${_names_arg} -DFILES=${_files_arg}
            -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
    DEPENDS ${_inputs} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
    COMMENT "Embedding the viewer's pages"
    VERBATIM)

add_library(sb_viewer STATIC html.cpp motion_page.cpp audit_page.cpp
            ${CMAKE_CURRENT_BINARY_DIR}/page_assets.cpp)
target_link_libraries(sb_viewer PUBLIC sb_motion sb_metrics sb_coord_store sb_util
                      PRIVATE spdlog::spdlog)
sb_expose_headers(sb_viewer examples/viewer html.h motion_page.h audit_page.h page_assets.h)
sb_set_warnings(sb_viewer)
