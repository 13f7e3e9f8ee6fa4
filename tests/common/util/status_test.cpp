#include "common/util/status.h"

#include <catch2/catch.hpp>

namespace {
sb::Result<int> half(int x) {
    if (x % 2 != 0) return sb::Status::invalid_argument(std::to_string(x) + " is odd");
    return x / 2;
}
sb::Result<int> quarter(int x) {
    SB_ASSIGN_OR_RETURN(int h, half(x));
    SB_ASSIGN_OR_RETURN(int q, half(h));
    return q;
}
}  // namespace

TEST_CASE("status: results carry a value or the first error", "[util]") {
    CHECK(quarter(8).value() == 2);
    auto r = quarter(6);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().code() == sb::StatusCode::kInvalidArgument);
    CHECK(r.status().message() == "3 is odd");
    CHECK(r.status().with_prefix("a.bvh:3").message() == "a.bvh:3: 3 is odd");
    sb::Result<int> from_ok = sb::Status();
    CHECK_FALSE(from_ok.ok());
    CHECK(from_ok.status().code() == sb::StatusCode::kInternal);
}
