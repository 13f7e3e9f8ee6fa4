#include "common/util/names.h"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

using sb::util::check_name;
using sb::util::is_valid_name;

TEST_CASE("names: one rule for style and site names, one message", "[util]") {
    for (const std::string& good :
         std::vector<std::string>{"a", "9", "clinic-a_2", std::string(64, 'z')}) {
        INFO(good);
        CHECK(is_valid_name(good));
        CHECK(check_name(good, "--style").ok());
    }
    // Names that could leave a store's directory, or that differ only in case or look.
    for (const std::string& bad :
         std::vector<std::string>{"", "..", "../walk", "walk/1", "Walk", "-walk", "_walk", "wa lk",
                                  std::string(65, 'a'), std::string("wa\0lk", 5)}) {
        INFO(bad);
        CHECK_FALSE(is_valid_name(bad));
        CHECK(check_name(bad, "x").code() == sb::StatusCode::kInvalidArgument);
    }
    CHECK(check_name("Happy Walk", "--style").message() ==
          "--style \"Happy Walk\" is not a valid name (1 to 64 of a-z, 0-9, '_' and '-', starting "
          "with a letter or digit)");
    // A name from a peer is shown bounded and printable.
    CHECK(check_name(std::string(100, 'A') + "\n", "field 'site'")
              .message()
              .find("\"" + std::string(64, 'A') + "...\"") != std::string::npos);
    CHECK(sb::util::quote_untrusted("a\"b\x01") == "\"a\\x22b\\x01\"");
}
