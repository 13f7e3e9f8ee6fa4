#pragma once

#include <functional>
#include <string>
#include <string_view>

#include "common/net/identity.h"
#include "common/util/clock.h"
#include "coordinator/server/audit_recorder.h"
#include "coordinator/server/limits.h"
#include "coordinator/server/replies.h"
#include "coordinator/server/server.h"
#include "coordinator/server/transfer_job.h"

// A transfer thread's work (job_queue.h): runs one accepted transfer on the coordinator itself
// through the TransferHandler, stopping it at a diffusion step when its client disconnected or
// its deadline (transfer_deadline from when it starts, unless the broker fixed one) passed;
// records the outcome ("transfer-reply": sent, or failed with a fixed code) and builds the
// reply, with a signed receipt when the client asked for one. A job the broker re-runs to check
// a worker's result (TransferJob::check_worker) also compares the bytes: a "worker-check" record
// either way, and on a mismatch the worker's key is revoked.
namespace sb::coord {

class LocalTransferRunner {
public:
    // Revokes a worker's key (the allowlist), for a result that failed its check.
    using RevokeWorker = std::function<Status(const std::string& worker)>;

    // References must outlive the runner; `identity` signs the receipts; deadlines are read
    // from `clock`.
    LocalTransferRunner(const ServerLimits& limits, TransferHandler run_transfer,
                        AuditRecorder& audit, const net::SecretIdentity& identity,
                        const util::Clock& clock, RevokeWorker revoke_worker);

    // Runs `job`; the reply to send to its client. Called from several threads at once.
    Outgoing run(const TransferJob& job) const;

private:
    // Compares the coordinator's `output` of `job` with the worker's, records the verdict and
    // revokes the worker on a mismatch; true when they are the same.
    bool check_worker_result(const TransferJob& job, std::string_view output) const;

    const ServerLimits& limits_;
    TransferHandler run_transfer_;
    AuditRecorder& audit_;
    const net::SecretIdentity& identity_;
    const util::Clock& clock_;
    RevokeWorker revoke_worker_;
};

}  // namespace sb::coord
