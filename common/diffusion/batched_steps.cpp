#include "common/diffusion/batched_steps.h"

#include <ATen/Parallel.h>
#include <time.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace sb::diffusion {

Status BatchOptions::validate() const {
    if (max_batch < 1 || max_batch > 4096) {
        return Status::invalid_argument("transfer batch " + std::to_string(max_batch) +
                                        " outside [1, 4096] windows");
    }
    if (!(queue_delay_ms >= 0.0 && queue_delay_ms <= 1000.0)) {
        return Status::invalid_argument("transfer batch queue delay " +
                                        std::to_string(queue_delay_ms) + " ms outside [0, 1000]");
    }
    if (torch_threads < 1 || torch_threads > 64) {
        return Status::invalid_argument("batch torch threads " + std::to_string(torch_threads) +
                                        " outside [1, 64]");
    }
    return {};
}

namespace {

using Clock = std::chrono::steady_clock;
using torch::autograd::AutogradContext;

double thread_cpu_s() {
    timespec ts{};
    ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}
using torch::autograd::variable_list;

class BatchedWindowDenoiser;

// The stacked graph of one forward with gradient (KMCG), kept until every member transfer has
// sent the cotangent of its rows (or dropped out), then one backward serves them all.
struct Graph {
    at::Tensor input;   // [U, W, F] the stacked iterates, a leaf that requires grad
    at::Tensor output;  // [R, W, F] the decoder's x0 over them (R >= U: guided pairs)
    struct Member {
        int64_t offset = 0;        // first output row
        int64_t rows = 0;          // output rows of this transfer (2N guided, else N)
        int64_t input_offset = 0;  // first input row
        int64_t input_rows = 0;    // N
        at::Tensor cotangent;      // [rows, W, F]; undefined: dropped out (zeros)
        bool sent = false;
    };
    std::vector<Member> members;
    int unsent = 0;       // members that have not sent yet
    bool done = false;    // the backward ran (or failed)
    at::Tensor gradient;  // [U, W, F] d(sum of cotangent . output) / d input
    std::exception_ptr error;
};

// One model call of one transfer, queued for a batch. Lives on the caller's stack while it waits.
struct Call {
    BatchedWindowDenoiser* client = nullptr;
    at::Tensor x;       // [N, W, F]
    at::Tensor rows;    // [R] int64: output row r from x[rows[r]]; undefined: R = N, in order
    size_t step = 0;    // index into the grid (the client's cache)
    bool grad = false;  // with gradient: keep the graph for a backward
    Clock::time_point queued_at;
    bool done = false;
    at::Tensor x0;                 // [N, W, F] the result
    std::shared_ptr<Graph> graph;  // with gradient: the graph and this call's member in it
    size_t member = 0;
    std::exception_ptr error;

    int64_t output_rows() const { return rows.defined() ? rows.size(0) : x.size(0); }
};

}  // namespace

struct StepBatcher::State {
    explicit State(const BatchOptions& o) : options(o) {}

    BatchOptions options;
    mutable std::mutex mutex;
    std::condition_variable wake;       // to the thread: a call queued, a cotangent sent, stop
    std::condition_variable delivered;  // to the clients: results are in
    std::deque<Call*> queue;            // forward calls in arrival order
    std::vector<std::shared_ptr<Graph>> graphs;  // waiting for their members' cotangents
    int clients = 0;                             // window denoisers bound to the batcher
    int waiting = 0;  // calls and sent cotangents not yet served (one per client at most)
    bool held = false;
    bool stopping = false;
    BatchStats stats;
    std::thread thread;

    // ---- the clients' side (their own threads) ----
    void add_client() {
        std::lock_guard guard(mutex);
        ++clients;
        wake.notify_one();
    }
    void remove_client() {
        std::lock_guard guard(mutex);
        --clients;
        wake.notify_one();  // the rest may all be waiting now
    }
    at::Tensor forward(BatchedWindowDenoiser& client, const at::Tensor& x, const at::Tensor& rows,
                       size_t step, bool grad, std::shared_ptr<Graph>* graph, size_t* member);
    at::Tensor backward(const std::shared_ptr<Graph>& graph, size_t member,
                        const at::Tensor& cotangent);
    void drop(const std::shared_ptr<Graph>& graph, size_t member);

    // ---- the batcher's thread ----
    void run();
    void run_forward(std::vector<Call*>& calls);
    double stack_cpu_s = 0;  // the thread's own tally, copied into stats under the lock
    static void run_backward(Graph& graph);
};

namespace {

// A window denoiser whose model calls go through the batcher: it prepares the model's cache for
// its condition on its own thread (as CachedModelDenoiser) and queues each call.
class BatchedWindowDenoiser final : public X0Denoiser {
public:
    // guidance as CachedModelDenoiser: g != 1 runs x over [condition; null condition] (2N
    // rows per call from N inputs, guided_rows) and returns x0_null + g (x0_cond - x0_null),
    // the same operations.
    BatchedWindowDenoiser(StepBatcher::State& batcher, model::Denoiser denoiser,
                          const at::Tensor& condition, const DdimGrid& grid, double guidance)
        : batcher_(batcher),
          denoiser_(std::move(denoiser)),
          guidance_(guidance),
          timesteps_(grid.timesteps) {
        TORCH_CHECK(condition.dim() == 3, "expected condition [N, W, C], got ", condition.sizes());
        TORCH_CHECK(std::isfinite(guidance) && guidance >= 0,
                    "guidance must be finite and >= 0, got ", guidance);
        {
            torch::NoGradGuard no_grad;
            if (guidance_ == 1.0) {
                cache_ = denoiser_->prepare(condition, timesteps_);
            } else {
                const int64_t n = condition.size(0);
                const at::Tensor keep =
                    torch::cat({torch::ones({n}, torch::kBool), torch::zeros({n}, torch::kBool)});
                cache_ = denoiser_->prepare(torch::cat({condition, condition}), timesteps_, keep);
                guided_rows_ = guided_rows(n);
            }
        }
        batcher_.add_client();
    }
    ~BatchedWindowDenoiser() override {
        if (graph_) batcher_.drop(graph_, member_);
        batcher_.remove_client();
    }
    BatchedWindowDenoiser(const BatchedWindowDenoiser&) = delete;
    BatchedWindowDenoiser& operator=(const BatchedWindowDenoiser&) = delete;

    // x_t: [N, W, F] (N the windows of the condition, or any N for a condition of one window).
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override;

    // For BatchedStep: the forward keeps the graph's ticket, the backward spends it.
    // x_t: [N, W, F] -> [2N, W, F] guided (conditioned rows, then null rows), else [N, W, F].
    at::Tensor forward_with_graph(const at::Tensor& x_t, size_t step) {
        if (graph_) {  // a forward with gradient that never saw its backward
            batcher_.drop(graph_, member_);
            graph_.reset();
        }
        return batcher_.forward(*this, x_t, guided_rows_, step, /*grad=*/true, &graph_, &member_);
    }
    at::Tensor backward(const at::Tensor& cotangent) {
        TORCH_CHECK(graph_, "batched KMCG step: a second backward through one model call");
        const std::shared_ptr<Graph> graph = std::move(graph_);
        graph_.reset();
        return batcher_.backward(graph, member_, cotangent);
    }

    const model::Denoiser& denoiser() const { return denoiser_; }
    const model::DenoiserCache& cache() const { return cache_; }

private:
    StepBatcher::State& batcher_;
    model::Denoiser denoiser_;
    model::DenoiserCache cache_;  // guided: over [condition; null condition], 2N rows
    double guidance_ = 1.0;
    at::Tensor guided_rows_;  // guided: guided_rows(N); else undefined
    std::vector<int64_t> timesteps_;
    std::shared_ptr<Graph> graph_;  // of the last forward with gradient, until its backward
    size_t member_ = 0;
};

// Routes autograd through the batcher: the forward is a queued call with gradient, the backward
// sends this transfer's cotangent and returns its rows of the stacked backward.
class BatchedStep : public torch::autograd::Function<BatchedStep> {
public:
    static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x_t,
                              BatchedWindowDenoiser* client, int64_t step) {
        // The context holds IValues only: the client (which outlives the graph: the graph is
        // local to one KMCG step of the transfer that owns the client) goes in as an integer.
        ctx->saved_data["client"] = static_cast<int64_t>(reinterpret_cast<intptr_t>(client));
        return client->forward_with_graph(x_t, static_cast<size_t>(step));
    }

    static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
        auto* client = reinterpret_cast<BatchedWindowDenoiser*>(
            static_cast<intptr_t>(ctx->saved_data["client"].toInt()));
        return {client->backward(grad_outputs[0]), at::Tensor(), at::Tensor()};
    }
};

at::Tensor BatchedWindowDenoiser::predict_x0(const at::Tensor& x_t, int64_t t) {
    const auto it = std::lower_bound(timesteps_.begin(), timesteps_.end(), t);
    TORCH_CHECK(it != timesteps_.end() && *it == t, "diffusion time ", t,
                " is not on the grid this denoiser was prepared for");
    const bool guided = guidance_ != 1.0;
    const int64_t condition_rows = cache_.condition.summary.size(0) / (guided ? 2 : 1);
    TORCH_CHECK(x_t.dim() == 3 && x_t.size(1) == cache_.condition.frames &&
                    (x_t.size(0) == condition_rows || (condition_rows == 1 && !guided)),
                "batched denoiser: expected x_t [", condition_rows, ", ", cache_.condition.frames,
                ", F], got ", x_t.sizes());
    const auto step = static_cast<size_t>(it - timesteps_.begin());
    const at::Tensor x0 =
        at::GradMode::is_enabled() && x_t.requires_grad()
            ? BatchedStep::apply(x_t, this, static_cast<int64_t>(step))
            : batcher_.forward(*this, x_t, guided_rows_, step, /*grad=*/false, nullptr, nullptr);
    if (!guided) return x0;
    const int64_t n = x_t.size(0);
    const at::Tensor conditional = x0.narrow(0, 0, n);
    const at::Tensor null = x0.narrow(0, n, n);
    return null + guidance_ * (conditional - null);
}

// Whether two calls may share a forward: the same model module, mode and row shape.
bool same_group(const Call& a, const Call& b) {
    return a.client->denoiser().get() == b.client->denoiser().get() && a.grad == b.grad &&
           a.x.size(1) == b.x.size(1) && a.x.size(2) == b.x.size(2) &&
           a.x.scalar_type() == b.x.scalar_type();
}

// t with its batch dim expanded to `rows` (a condition of one window serving several rows).
at::Tensor with_rows(const at::Tensor& t, int64_t rows) {
    if (t.size(0) == rows) return t;
    std::vector<int64_t> sizes = t.sizes().vec();
    sizes[0] = rows;
    return t.expand(sizes);
}

// The calls' condition states and step time states stacked row-wise, in call order:
// condition memory per layer [R, W, h, hd], FiLM [R, 1, d], time tokens' keys/values
// [R, 2, h, hd] (each call's [1, 2, h, hd] expanded over its rows).
void stack_states(const std::vector<Call*>& calls, model::ConditionState& condition,
                  model::TimeState& time) {
    const model::DenoiserCache& first = calls.front()->client->cache();
    const size_t layers = first.condition.memory.size();
    condition.frames = first.condition.frames;
    condition.memory.resize(layers);
    time.film.resize(layers);
    time.memory.resize(layers);
    std::vector<at::Tensor> parts;
    parts.reserve(calls.size());
    auto stack = [&](auto&& piece) {
        parts.clear();
        for (const Call* call : calls)
            parts.push_back(with_rows(piece(*call), call->output_rows()));
        return at::cat(parts, /*dim=*/0);
    };
    auto step_state = [](const Call& call) -> const model::TimeState& {
        return call.client->cache().steps[call.step];
    };
    for (size_t l = 0; l < layers; ++l) {
        condition.memory[l].keys =
            stack([&](const Call& c) { return c.client->cache().condition.memory[l].keys; });
        condition.memory[l].values =
            stack([&](const Call& c) { return c.client->cache().condition.memory[l].values; });
        for (int k = 0; k < 3; ++k) {
            time.film[l].scale[k] =
                stack([&](const Call& c) { return step_state(c).film[l].scale[k]; });
            time.film[l].shift[k] =
                stack([&](const Call& c) { return step_state(c).film[l].shift[k]; });
        }
        time.memory[l].keys = stack([&](const Call& c) { return step_state(c).memory[l].keys; });
        time.memory[l].values =
            stack([&](const Call& c) { return step_state(c).memory[l].values; });
    }
}

// The calls' inputs stacked row-wise, in call order ([U, W, F], detached), and the decoder's
// rows over them ([R] int64, each call's rows offset by its first input; undefined when every
// call takes its inputs in order, one row each).
void stack_inputs(const std::vector<Call*>& calls, at::Tensor& x, at::Tensor& rows) {
    std::vector<at::Tensor> xs, indices;
    bool in_order = true;
    int64_t offset = 0;
    for (const Call* call : calls) {
        xs.push_back(call->x.detach());
        in_order = in_order && !call->rows.defined();
        indices.push_back(call->rows.defined() ? call->rows + offset
                                               : at::arange(offset, offset + call->x.size(0),
                                                            at::TensorOptions(at::kLong)));
        offset += call->x.size(0);
    }
    x = at::cat(xs, /*dim=*/0);
    rows = in_order ? at::Tensor() : at::cat(indices, /*dim=*/0);
}

}  // namespace

at::Tensor StepBatcher::State::forward(BatchedWindowDenoiser& client, const at::Tensor& x,
                                       const at::Tensor& rows, size_t step, bool grad,
                                       std::shared_ptr<Graph>* graph, size_t* member) {
    Call call;
    call.client = &client;
    call.x = x;
    call.rows = rows;
    call.step = step;
    call.grad = grad;
    {
        std::unique_lock lock(mutex);
        TORCH_CHECK(!stopping, "batched transfer step: the batcher is shutting down");
        call.queued_at = Clock::now();
        queue.push_back(&call);
        ++waiting;
        wake.notify_one();
        delivered.wait(lock, [&] { return call.done; });
    }
    if (call.error) std::rethrow_exception(call.error);
    if (graph != nullptr) {
        *graph = std::move(call.graph);
        *member = call.member;
    }
    return call.x0;
}

at::Tensor StepBatcher::State::backward(const std::shared_ptr<Graph>& graph, size_t member,
                                        const at::Tensor& cotangent) {
    const Graph::Member* self = nullptr;
    {
        std::unique_lock lock(mutex);
        Graph::Member& m = graph->members[member];
        m.cotangent = cotangent;
        m.sent = true;
        --graph->unsent;
        ++waiting;
        wake.notify_one();
        delivered.wait(lock, [&] { return graph->done; });
        self = &m;
    }
    if (graph->error) std::rethrow_exception(graph->error);
    return graph->gradient.narrow(0, self->input_offset, self->input_rows).clone();
}

void StepBatcher::State::drop(const std::shared_ptr<Graph>& graph, size_t member) {
    std::lock_guard guard(mutex);
    Graph::Member& m = graph->members[member];
    if (m.sent) return;
    m.sent = true;  // no cotangent: zeros for its rows
    --graph->unsent;
    wake.notify_one();
}

void StepBatcher::State::run() {
    at::set_num_threads(options.torch_threads);
    const auto delay = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double, std::milli>(options.queue_delay_ms));
    std::unique_lock lock(mutex);
    while (true) {
        // A KMCG step whose members have all sent their cotangents goes first: its transfers
        // are waiting mid-step.
        auto ready = std::find_if(graphs.begin(), graphs.end(),
                                  [](const std::shared_ptr<Graph>& g) { return g->unsent == 0; });
        if (ready != graphs.end()) {
            std::shared_ptr<Graph> graph = *ready;
            graphs.erase(ready);
            int served = 0;
            bool any_cotangent = false;
            for (const Graph::Member& m : graph->members) {
                served += m.cotangent.defined() ? 1 : 0;
                any_cotangent = any_cotangent || m.cotangent.defined();
            }
            lock.unlock();
            const double cpu_start = thread_cpu_s();
            if (any_cotangent) run_backward(*graph);
            const double cpu = thread_cpu_s() - cpu_start;
            lock.lock();
            stats.model_cpu_s += cpu;
            graph->done = true;
            waiting -= served;
            if (any_cotangent) ++stats.backward_calls;
            delivered.notify_all();
            continue;
        }
        if (!queue.empty() && (!held || stopping)) {
            // The calls that may share a forward with the oldest one, in arrival order, up to
            // max_batch rows (the oldest always goes, however many rows it has).
            const Call& oldest = *queue.front();
            std::vector<Call*> batch;
            int64_t rows = 0, group_rows = 0;
            for (Call* call : queue) {
                if (!same_group(*call, oldest)) continue;
                const int64_t n = call->output_rows();
                group_rows += n;
                if (batch.empty() || rows + n <= options.max_batch) {
                    batch.push_back(call);
                    rows += n;
                }
            }
            const bool full = group_rows >= options.max_batch;
            const bool everyone = waiting >= clients;
            const Clock::time_point deadline = oldest.queued_at + delay;
            if (full || everyone || stopping || Clock::now() >= deadline) {
                for (Call* call : batch) queue.erase(std::find(queue.begin(), queue.end(), call));
                lock.unlock();
                const double cpu_start = thread_cpu_s();
                run_forward(batch);
                const double cpu = thread_cpu_s() - cpu_start;
                lock.lock();
                stats.model_cpu_s += cpu;
                stats.stack_cpu_s = stack_cpu_s;
                for (Call* call : batch) {
                    call->done = true;
                    if (call->graph) graphs.push_back(call->graph);
                }
                // Several calls share one graph: register it once.
                std::sort(graphs.begin(), graphs.end());
                graphs.erase(std::unique(graphs.begin(), graphs.end()), graphs.end());
                waiting -= static_cast<int>(batch.size());
                ++stats.forward_calls;
                stats.rows += rows;
                stats.requests += static_cast<int64_t>(batch.size());
                stats.shared_calls += batch.size() > 1 ? 1 : 0;
                stats.max_rows = std::max(stats.max_rows, rows);
                if (batch.size() > 1) stats.max_shared_rows = std::max(stats.max_shared_rows, rows);
                stats.max_requests =
                    std::max(stats.max_requests, static_cast<int64_t>(batch.size()));
                delivered.notify_all();
                continue;
            }
            wake.wait_until(lock, deadline);
            continue;
        }
        if (stopping) break;
        wake.wait(lock);
    }
    // Stopping with a KMCG step still waiting for a member that never sent (a client outliving
    // the batcher, against the contract): fail it rather than hang.
    for (const std::shared_ptr<Graph>& graph : graphs) {
        graph->error = std::make_exception_ptr(
            std::runtime_error("batched transfer step: the batcher stopped mid-step"));
        graph->done = true;
    }
    graphs.clear();
    delivered.notify_all();
}

void StepBatcher::State::run_forward(std::vector<Call*>& calls) {
    // As on the transfers' own threads (ddim_invert, kmcg_decode): no gradient unless asked.
    torch::NoGradGuard no_grad;
    try {
        const Call& first = *calls.front();
        model::Denoiser denoiser = first.client->denoiser();  // a handle: its calls are not const
        if (!first.grad) {
            if (calls.size() == 1) {
                // Alone: exactly the unbatched call.
                Call& call = *calls.front();
                call.x0 =
                    denoiser->forward_cached(call.x, call.step, call.client->cache(), call.rows);
                return;
            }
            at::Tensor x0;
            {
                c10::InferenceMode inference;
                model::ConditionState condition;
                model::TimeState time;
                const double stack_start = thread_cpu_s();
                stack_states(calls, condition, time);
                at::Tensor x, rows;
                stack_inputs(calls, x, rows);
                stack_cpu_s += thread_cpu_s() - stack_start;
                x0 = denoiser->decode(x, condition, time, rows);
            }
            int64_t offset = 0;
            for (Call* call : calls) {
                const int64_t n = call->output_rows();
                call->x0 = x0.narrow(0, offset, n).clone();  // a normal tensor, as forward_cached
                offset += n;
            }
            return;
        }
        auto graph = std::make_shared<Graph>();
        at::Tensor rows;
        if (calls.size() == 1) {
            graph->input = first.x.detach();
            rows = first.rows;
        } else {
            stack_inputs(calls, graph->input, rows);
        }
        graph->input.requires_grad_(true);
        {
            torch::AutoGradMode grad_mode(true);
            if (calls.size() == 1) {
                const model::DenoiserCache& cache = first.client->cache();
                graph->output =
                    denoiser->decode(graph->input, cache.condition, cache.steps[first.step], rows);
            } else {
                model::ConditionState condition;
                model::TimeState time;
                const double stack_start = thread_cpu_s();
                stack_states(calls, condition, time);  // no gradient: the caches need none
                stack_cpu_s += thread_cpu_s() - stack_start;
                graph->output = denoiser->decode(graph->input, condition, time, rows);
            }
        }
        int64_t offset = 0, input_offset = 0;
        for (size_t i = 0; i < calls.size(); ++i) {
            Call& call = *calls[i];
            const int64_t n = call.output_rows();
            const int64_t inputs = call.x.size(0);
            graph->members.push_back({offset, n, input_offset, inputs, {}, false});
            call.x0 = graph->output.narrow(0, offset, n).detach().clone();
            call.graph = graph;
            call.member = i;
            offset += n;
            input_offset += inputs;
        }
        graph->unsent = static_cast<int>(calls.size());
    } catch (...) {
        const std::exception_ptr error = std::current_exception();
        for (Call* call : calls) {
            call->error = error;
            call->graph.reset();
        }
    }
}

void StepBatcher::State::run_backward(Graph& graph) {
    try {
        std::vector<at::Tensor> parts;
        for (const Graph::Member& m : graph.members) {
            parts.push_back(m.cotangent.defined()
                                ? m.cotangent
                                : at::zeros_like(graph.output.narrow(0, m.offset, m.rows)));
        }
        const at::Tensor grad_output = parts.size() == 1 ? parts.front() : at::cat(parts, 0);
        graph.gradient =
            torch::autograd::grad({graph.output}, {graph.input}, {grad_output})[0].detach();
    } catch (...) {
        graph.error = std::current_exception();
    }
    graph.input = at::Tensor();
    graph.output = at::Tensor();
}

StepBatcher::StepBatcher(const BatchOptions& options) : state_(std::make_unique<State>(options)) {
    const Status valid = options.validate();
    TORCH_CHECK(valid.ok(), valid.message());
    state_->thread = std::thread([state = state_.get()] { state->run(); });
}

StepBatcher::~StepBatcher() {
    {
        std::lock_guard guard(state_->mutex);
        state_->stopping = true;
    }
    state_->wake.notify_one();
    state_->thread.join();
}

WindowDenoiserFactory StepBatcher::window_denoisers() {
    State* state = state_.get();
    return [state](const model::Denoiser& denoiser, const at::Tensor& condition,
                   const DdimGrid& grid, double guidance) -> std::unique_ptr<X0Denoiser> {
        return std::make_unique<BatchedWindowDenoiser>(*state, denoiser, condition, grid, guidance);
    };
}

void StepBatcher::hold() {
    std::lock_guard guard(state_->mutex);
    state_->held = true;
}

void StepBatcher::release() {
    {
        std::lock_guard guard(state_->mutex);
        state_->held = false;
    }
    state_->wake.notify_one();
}

BatchStats StepBatcher::stats() const {
    std::lock_guard guard(state_->mutex);
    return state_->stats;
}

int StepBatcher::clients() const {
    std::lock_guard guard(state_->mutex);
    return state_->clients;
}

int StepBatcher::queued() const {
    std::lock_guard guard(state_->mutex);
    return static_cast<int>(state_->queue.size());
}

}  // namespace sb::diffusion
