# The independent FK scorer (examples/fk_check/fk_score.py): known answers on synthetic files.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME fk_check.self_test
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/fk_check/fk_score.py --self-test)
set_tests_properties(fk_check.self_test PROPERTIES LABELS "unit,examples" TIMEOUT 60)
