#pragma once

#include <filesystem>
#include <iostream>
#include <string>

#include "common/util/status.h"

// `site_trainer keygen` as a library call: run_keygen writes a new identity (NAME.key, mode 0600,
// and NAME.pub), print() says where and gives the fingerprint to read out of band.
namespace sb::site {

struct KeygenOptions {
    std::filesystem::path out;  // directory for the key files (created if missing)
    std::string name = "site";  // file name stem: NAME.key and NAME.pub

    // A plain file name stem (no '/', not starting with '.'): the usage check of keygen.
    Status validate() const;
};

struct KeygenReport {
    std::filesystem::path secret_key;  // OUT/NAME.key: Ed25519 signing and CURVE secret keys
    std::filesystem::path public_key;  // OUT/NAME.pub: what the coordinator's operator registers
    std::string fingerprint;           // of the public keys, as `coordinator sites add` prints it
};

// Errors: the usage error of validate(); an existing key file (never overwritten); I/O errors.
Result<KeygenReport> run_keygen(const KeygenOptions& options);
void print(const KeygenReport& report, std::ostream& out = std::cout);

}  // namespace sb::site
