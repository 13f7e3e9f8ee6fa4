#pragma once

#include <cstdint>
#include <iostream>
#include <string>

#include "common/net/protocol.h"
#include "common/util/status.h"

// `site_trainer publish` as a library call: run_publish signs a model directory's bundle with the
// site's key and uploads it to a coordinator (progress on stderr), print() shows the
// coordinator's signed receipt as text or JSON.
namespace sb::site {

struct PublishOptions {
    std::string model_dir;        // model directory written by `site_trainer train`
    std::string key;              // this site's secret key file (site_trainer keygen)
    std::string coordinator;      // the coordinator's endpoint, tcp://HOST:PORT
    std::string coordinator_key;  // the coordinator's public key file (coordinator.pub), pinned
    std::string audit;            // a passed `site_trainer audit --out` summary to attach; or empty
    int timeout_s = 60;           // seconds per request, reconnects included

    // The usage check of publish: --coordinator is tcp://HOST:PORT.
    Status validate() const;
};

struct PublishReport {
    net::ReceiptReply receipt;  // the coordinator's, its signature checked against the pinned key
    uint64_t bytes = 0;         // manifest, signature and weights
    uint64_t resumed_from = 0;  // byte offset an earlier interrupted upload had reached; 0: none
    double seconds = 0;         // wall time of the upload
};

// Errors: the usage error of validate(); unreadable keys or model files; an audit summary that
// is not of these weights or failed (named with --audit); a key the coordinator does not know
// with the role site; the coordinator's refusal of the bundle, with its reason.
Result<PublishReport> run_publish(const PublishOptions& options);
// JSON: the receipt's fields with "bytes", "resumed_from" and "seconds" (pretty-printed).
void print(const PublishReport& report, bool json, std::ostream& out = std::cout);

}  // namespace sb::site
