#pragma once

#include <iostream>
#include <string>

#include "common/util/status.h"
#include "site_trainer/audit.h"

// `site_trainer audit` as a library call: run_audit runs the memorization audit (audit.h; progress
// lines on stderr) and writes the summary publish --audit attaches, print() renders the report,
// audit_verdict() is the command's exit status.
namespace sb::site {

struct AuditCommandOptions {
    AuditOptions audit;        // the model, the two sets of files, the tests and the thresholds
    std::string summary_path;  // where to write the summary (JSON) publish --audit attaches;
                               // empty: not written. Written whatever the verdict.
    int threads = 1;           // LibTorch intra-op threads
};

// Sets LibTorch's thread count, runs the audit, writes the summary. Errors: those of run_audit
// (audit.h); an unwritable summary path (named with --out). A failed verdict is a report.
Result<AuditReport> run_audit(const AuditCommandOptions& options);
// JSON: to_json(report), pretty-printed; text: format_audit_report(report).
void print(const AuditReport& report, bool json, std::ostream& out = std::cout);
// Ok when the verdict is pass; else Cancelled naming the model, the failed tests and what to do.
Status audit_verdict(const AuditReport& report);

}  // namespace sb::site
