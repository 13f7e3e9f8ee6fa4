# The evaluation harness (examples/evaluate) end to end on real BVH and untrained tiny models.
sb_add_test(test_evaluate
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/evaluate_test.cpp
                    ${PROJECT_SOURCE_DIR}/tests/coordinator/transfer/model_fixture.cpp
            LABELS integration examples
            DEPENDS evaluate synth_motion)

sb_add_test(test_evaluation
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/evaluation_unit_test.cpp
            LIBS sb_evaluate
            LABELS unit examples)
