# The browser pages of examples/viewer in headless Chromium (node scripts in viewer/): a fixture
# that builds a small store with the project's programs (two sites with tiny models, a
# coordinator on 127.0.0.1, a client's transfers and receipts, refusals) and writes the pages,
# then one test per page. Without Chromium or examples/viewer/node_modules they exit 77 and CTest
# reports them skipped, unless SB_REQUIRE_BROWSER=1 (.ci/test sets it): then they fail.
find_program(SB_NODE node)
set(_sb_viewer_dir ${CMAKE_CURRENT_LIST_DIR}/viewer)
set(_sb_viewer_work ${CMAKE_CURRENT_BINARY_DIR}/viewer)
if(SB_NODE)
    set(_sb_viewer_run ${SB_NODE})
else()
    # No node: each test says so and exits 77 (skipped, or failed with SB_REQUIRE_BROWSER=1).
    set(_sb_viewer_run /bin/sh ${_sb_viewer_dir}/no_node.sh)
endif()
add_test(NAME "viewer: a store, transfers and their pages"
         COMMAND ${_sb_viewer_run} ${_sb_viewer_dir}/make_fixture.mjs --source ${PROJECT_SOURCE_DIR}
                 --build ${PROJECT_BINARY_DIR} --work ${_sb_viewer_work})
set_tests_properties("viewer: a store, transfers and their pages" PROPERTIES
    FIXTURES_SETUP sb_viewer_pages SKIP_RETURN_CODE 77 LABELS "examples,viewer" TIMEOUT 900)
foreach(_page motion audit)
    set(_test "viewer: the ${_page} page in headless Chromium")
    add_test(NAME "${_test}"
             COMMAND ${_sb_viewer_run} ${_sb_viewer_dir}/${_page}_page_test.mjs
                     --source ${PROJECT_SOURCE_DIR} --work ${_sb_viewer_work})
    set_tests_properties("${_test}" PROPERTIES
        FIXTURES_REQUIRED sb_viewer_pages SKIP_RETURN_CODE 77 LABELS "examples,viewer,browser"
        TIMEOUT 600)
endforeach()

# The pages' data without a browser (html.h, motion_page.h, audit_page.h).
sb_add_test(test_viewer SOURCES ${CMAKE_CURRENT_LIST_DIR}/viewer_test.cpp
            LIBS sb_viewer sb_synth TORCH_FREE LABELS examples viewer
            DEPENDS coordinator site_trainer)
