#include "server/batcher.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace dcm::server {

absl::StatusOr<std::unique_ptr<Batcher>> Batcher::Create(
    Options options, BatchComputeFn compute) {
  if (options.threads < 1)
    return absl::InvalidArgumentError("batcher threads: must be >= 1");
  if (options.max_batch_agents < 1)
    return absl::InvalidArgumentError("max_batch_agents: must be >= 1");
  if (options.max_queue < 1)
    return absl::InvalidArgumentError("max_queue: must be >= 1");
  if (options.max_queue_delay < absl::ZeroDuration())
    return absl::InvalidArgumentError("max_queue_delay: must be >= 0");
  if (!compute) return absl::InvalidArgumentError("compute: required");
  return std::unique_ptr<Batcher>(
      new Batcher(std::move(options), std::move(compute)));
}

Batcher::Batcher(Options options, BatchComputeFn compute)
    : options_(std::move(options)),
      compute_(std::move(compute)),
      free_slots_(options_.threads) {
  for (int i = 0; i < options_.threads; ++i)
    workers_.emplace_back([this] { WorkerLoop(); });
}

Batcher::~Batcher() { Shutdown(); }

absl::Status Batcher::Submit(BatchItem item) {
  const absl::Time now = absl::Now();
  if (item.deadline <= now) {
    if (options_.on_expired) options_.on_expired(1);
    return absl::DeadlineExceededError("deadline passed before queueing");
  }
  std::vector<Queued> alone;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return absl::UnavailableError("server is shutting down");
    if (static_cast<int>(queue_.size()) >= options_.max_queue) {
      return absl::ResourceExhaustedError(
          absl::StrCat("prediction queue full (", options_.max_queue,
                       " windows waiting); retry later"));
    }
    const bool nobody_waits = !options_.batching ||
                              options_.max_queue_delay == absl::ZeroDuration();
    if (options_.compute_inline && nobody_waits && queue_.empty() &&
        free_slots_ > 0) {
      --free_slots_;
      ++inline_computed_;
      alone.push_back({std::move(item), now});
    } else {
      queued_agents_ += static_cast<int64_t>(item.input.observed.size());
      queue_.push_back({std::move(item), now});
      return absl::OkStatus();
    }
  }
  Compute(alone, /*computed_inline=*/true);
  return absl::OkStatus();
}

void Batcher::Shutdown() {
  absl::MutexLock shutdown_lock(&shutdown_mu_);
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  for (std::thread& worker : workers_) worker.join();
  workers_.clear();
  // Inline computes still running on callers' threads.
  absl::MutexLock lock(&mu_);
  mu_.Await(absl::Condition(
      +[](Batcher* b) ABSL_NO_THREAD_SAFETY_ANALYSIS {
        return b->free_slots_ == b->options_.threads;
      },
      this));
}

int Batcher::QueueDepth() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(queue_.size());
}

int64_t Batcher::InlineComputed() const {
  absl::MutexLock lock(&mu_);
  return inline_computed_;
}

bool Batcher::Ready() const {
  return stopping_ || queue_.empty() ||
         queued_agents_ >= options_.max_batch_agents;
}

void Batcher::TakeBatch(std::vector<Queued>* batch,
                        std::vector<Queued>* expired) {
  const absl::Time now = absl::Now();
  std::deque<Queued> rest;
  const void* group = nullptr;
  bool have_group = false;
  int agents = 0;
  bool full = false;
  for (Queued& q : queue_) {
    const int n = static_cast<int>(q.item.input.observed.size());
    if (q.item.deadline <= now) {
      queued_agents_ -= n;
      expired->push_back(std::move(q));
      continue;
    }
    if (!have_group) {
      group = q.item.group;
      have_group = true;
    }
    const bool fits = batch->empty() ||
                      (options_.batching && agents + n <= options_.max_batch_agents);
    if (!full && q.item.group == group && fits) {
      agents += n;
      queued_agents_ -= n;
      batch->push_back(std::move(q));
      if (!options_.batching) full = true;
    } else {
      if (q.item.group == group) full = true;  // keep FIFO within a group
      rest.push_back(std::move(q));
    }
  }
  queue_.swap(rest);
}

void Batcher::WorkerLoop() {
  while (true) {
    std::vector<Queued> batch;
    std::vector<Queued> expired;
    {
      absl::MutexLock lock(&mu_);
      // Work is an item and a free slot (an inline compute may hold it).
      mu_.Await(absl::Condition(
          +[](Batcher* b) ABSL_NO_THREAD_SAFETY_ANALYSIS {
            return (b->stopping_ && b->queue_.empty()) ||
                   (!b->queue_.empty() && b->free_slots_ > 0);
          },
          this));
      if (queue_.empty()) return;  // stopping, nothing left
      if (options_.batching && !stopping_ &&
          options_.max_queue_delay > absl::ZeroDuration()) {
        const absl::Time until =
            queue_.front().enqueued + options_.max_queue_delay;
        mu_.AwaitWithDeadline(absl::Condition(this, &Batcher::Ready), until);
        if (queue_.empty() || free_slots_ == 0) continue;  // taken meanwhile
      }
      TakeBatch(&batch, &expired);
      if (!batch.empty()) --free_slots_;
    }
    if (!expired.empty() && options_.on_expired)
      options_.on_expired(static_cast<int>(expired.size()));
    for (Queued& q : expired) {
      q.item.done(absl::DeadlineExceededError(
                      "deadline passed while queued; not computed"),
                  BatchTiming{});
    }
    if (!batch.empty()) Compute(batch, /*computed_inline=*/false);
  }
}

void Batcher::Compute(std::vector<Queued>& batch, bool computed_inline) {
  std::vector<const serving::WindowInput*> inputs;
  int agents = 0;
  inputs.reserve(batch.size());
  for (const Queued& q : batch) {
    inputs.push_back(&q.item.input);
    agents += static_cast<int>(q.item.input.observed.size());
  }
  serving::PredictTiming compute_timing;
  const absl::Time start = absl::Now();
  absl::StatusOr<std::vector<serving::WindowSamples>> result =
      compute_(absl::MakeConstSpan(inputs), &compute_timing);
  const absl::Time end = absl::Now();
  {
    // The slot is free before the answers go out: a worker may start the
    // next batch while this thread writes them.
    absl::MutexLock lock(&mu_);
    ++free_slots_;
  }
  if (result.ok() && result->size() != batch.size()) {
    result = absl::InternalError(
        absl::StrCat("batch compute returned ", result->size(),
                     " windows for ", batch.size()));
  }
  if (options_.on_batch)
    options_.on_batch(static_cast<int>(batch.size()), agents);
  for (size_t i = 0; i < batch.size(); ++i) {
    BatchTiming timing;
    timing.queue_seconds = absl::ToDoubleSeconds(start - batch[i].enqueued);
    timing.inference_seconds = absl::ToDoubleSeconds(end - start);
    timing.compute = compute_timing;
    timing.batch_windows = static_cast<int>(batch.size());
    timing.batch_agents = agents;
    timing.computed_inline = computed_inline;
    if (result.ok()) {
      batch[i].item.done(std::move((*result)[i]), timing);
    } else {
      batch[i].item.done(result.status(), timing);
    }
  }
}

}  // namespace dcm::server
