#include "common/util/digest.h"

#include <catch2/catch.hpp>

TEST_CASE("digest: SHA-256 matches the FIPS 180-2 test vectors", "[util]") {
    CHECK(sb::util::sha256_hex(std::string_view("abc")) ==
          "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    CHECK(sb::util::sha256_hex(std::string_view("")) ==
          "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    sb::util::Sha256 h;
    h.update(std::string_view("a"));
    h.update(std::string_view("bc"));
    CHECK(sb::util::to_hex(h.finish()) == sb::util::sha256_hex(std::string_view("abc")));
}

TEST_CASE("digest: hex round trip refuses bad input", "[util]") {
    CHECK(sb::util::from_hex("00ff10").value() == std::string("\x00\xff\x10", 3));
    CHECK_FALSE(sb::util::from_hex("abc").ok());
    CHECK_FALSE(sb::util::from_hex("zz").ok());
}
