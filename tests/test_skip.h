#pragma once

#include <string>

namespace sb::test {

// Marks the running test as skipped, saying why (data it needs is absent): prints
// "SB_SKIPPED: <why>", which CTest reads as "skipped" (sb_add_test sets SKIP_REGULAR_EXPRESSION),
// so ctest lists the test as not run instead of passed. The test returns after calling it.
void skip(const std::string& why);

}  // namespace sb::test
