# Transfer workers: `coordinator serve` and `coordinator worker` processes on 127.0.0.1 (and
# one test with both in this process, to see the worker's log).
set(_sb_workers_dir ${CMAKE_CURRENT_LIST_DIR}/workers)
# The worker that the kill test stops once it holds a job.
sb_add_test_program(sb_test_pausing_worker
                    SOURCES ${_sb_workers_dir}/pausing_worker_main.cpp
                    LIBS sb_coord_commands)
sb_add_test(test_coordinator_workers
            SOURCES ${_sb_workers_dir}/workers_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/process.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/server_fixture.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/walk_models.cpp
                    ${PROJECT_SOURCE_DIR}/tests/common/diffusion/bridge_fixture.cpp
            LIBS sb_coord_commands
            LABELS coordinator workers integration
            DEPENDS coordinator site_trainer synth_motion sb_test_pausing_worker)
