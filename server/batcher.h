// Batcher: dynamic batching of prediction windows across concurrent
// requests. Callers Submit() one window each; worker threads take the queued
// windows of one group (one LoadedWeights) up to a number of agents, waiting
// at most `max_queue_delay` after the oldest item for more to arrive, and
// call the compute function once per batch. The queue is bounded (Submit
// fails with RESOURCE_EXHAUSTED when it is full) and deadlines are honoured:
// an item whose deadline passed is answered DEADLINE_EXCEEDED before any
// compute is spent on it.
//
// At most `threads` batches compute at once (compute slots). With
// `compute_inline`, a Submit that finds nothing queued and a slot free
// computes its item on the caller's thread: a lone request at light load
// is not handed to a worker and back (one thread wake-up less each way).
//
// The compute function is a parameter (the server passes
// serving::PredictWindows), so the batching policy is testable without a
// model.
//
// Thread-safe: Submit and QueueDepth may be called from any thread.
#ifndef DCM_SERVER_BATCHER_H_
#define DCM_SERVER_BATCHER_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "serving/servable.h"

namespace dcm::server {

// Where the time of one item went (seconds).
struct BatchTiming {
  double queue_seconds = 0.0;      // Submit -> its batch starts computing
  double inference_seconds = 0.0;  // the compute call of its batch
  // The compute call's own breakdown (what the compute function reports).
  serving::PredictTiming compute;
  int batch_windows = 0;           // windows in its batch
  int batch_agents = 0;            // agents in its batch
  bool computed_inline = false;    // on the Submit caller's thread
};

// One window to predict and where its answer goes.
struct BatchItem {
  serving::WindowInput input;
  // Items are batched only with items of the same group (the server uses the
  // LoadedWeights pointer: one generator call per weights version). Never
  // dereferenced.
  const void* group = nullptr;
  // absl::InfiniteFuture() = no deadline.
  absl::Time deadline = absl::InfiniteFuture();
  // Called exactly once, from a worker thread, or (compute_inline) from
  // Submit's caller before Submit returns; a failed Submit does not call it.
  // Must not block for long.
  std::function<void(absl::StatusOr<serving::WindowSamples>, BatchTiming)>
      done;
};

// Computes a batch; returns one WindowSamples per window, in order. All
// windows of one call share the item group. May fill the timing (never
// null).
using BatchComputeFn =
    std::function<absl::StatusOr<std::vector<serving::WindowSamples>>(
        absl::Span<const serving::WindowInput* const>,
        serving::PredictTiming*)>;

class Batcher {
 public:
  struct Options {
    // Worker threads computing batches. Default 1 (LibTorch has its own
    // intra-op threads).
    int threads = 1;
    // A batch holds at most this many agents (a single larger window still
    // forms a batch of its own). >= 1.
    int max_batch_agents = 512;
    // A worker waits at most this long after the oldest queued item before
    // computing a partial batch. 0 = compute what is queued at once: items
    // that arrive while a batch computes form the next batch.
    absl::Duration max_queue_delay = absl::ZeroDuration();
    // Compute a lone item on the Submit caller's thread when a compute slot
    // is free (only with max_queue_delay 0 or batching off, where nobody
    // waits for more items anyway).
    bool compute_inline = false;
    // Windows that may wait in the queue; Submit beyond it fails with
    // RESOURCE_EXHAUSTED. >= 1.
    int max_queue = 1024;
    // false = every batch is one window and nobody waits (benchmark baseline).
    bool batching = true;
    // Called after every computed batch (metrics); may be null.
    std::function<void(int windows, int agents)> on_batch;
    // Called with the number of windows answered DEADLINE_EXCEEDED without
    // any compute: refused by Submit (deadline already passed) or dropped
    // from the queue (deadline passed while waiting). Metrics; may be null.
    std::function<void(int windows)> on_expired;
  };

  // INVALID_ARGUMENT for bad options. Starts the workers.
  static absl::StatusOr<std::unique_ptr<Batcher>> Create(Options options,
                                                         BatchComputeFn compute);
  ~Batcher();  // Shutdown()s

  Batcher(const Batcher&) = delete;
  Batcher& operator=(const Batcher&) = delete;

  // Queues `item`. On OK its `done` runs later exactly once. Fails without
  // calling `done`: RESOURCE_EXHAUSTED when the queue is full, UNAVAILABLE
  // after Shutdown, DEADLINE_EXCEEDED when the deadline already passed.
  absl::Status Submit(BatchItem item) ABSL_LOCKS_EXCLUDED(mu_);

  // Stops accepting, computes everything still queued (expired items get
  // DEADLINE_EXCEEDED), then joins the workers. Blocks; idempotent.
  void Shutdown() ABSL_LOCKS_EXCLUDED(mu_);

  // Windows waiting in the queue now.
  int QueueDepth() const ABSL_LOCKS_EXCLUDED(mu_);

  // Items computed on a Submit caller's thread so far.
  int64_t InlineComputed() const ABSL_LOCKS_EXCLUDED(mu_);

 private:
  struct Queued {
    BatchItem item;
    absl::Time enqueued;
  };

  Batcher(Options options, BatchComputeFn compute);
  void WorkerLoop() ABSL_LOCKS_EXCLUDED(mu_);
  // True when a worker should take a batch now.
  bool Ready() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Moves expired items to `expired` and the next batch to `batch`.
  void TakeBatch(std::vector<Queued>* batch, std::vector<Queued>* expired)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Computes `batch` (one slot already taken) and answers every item.
  void Compute(std::vector<Queued>& batch, bool computed_inline)
      ABSL_LOCKS_EXCLUDED(mu_);

  const Options options_;
  const BatchComputeFn compute_;
  mutable absl::Mutex mu_;
  std::deque<Queued> queue_ ABSL_GUARDED_BY(mu_);
  int64_t queued_agents_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  // Compute slots not in use (options_.threads at rest).
  int free_slots_ ABSL_GUARDED_BY(mu_);
  int64_t inline_computed_ ABSL_GUARDED_BY(mu_) = 0;
  std::vector<std::thread> workers_;
  absl::Mutex shutdown_mu_;
};

}  // namespace dcm::server

#endif  // DCM_SERVER_BATCHER_H_
