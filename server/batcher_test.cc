#include "server/batcher.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "absl/synchronization/notification.h"

namespace dcm::server {
namespace {

// A window of `agents` agents whose first point's x tags it, so the fake
// compute can answer per window.
serving::WindowInput Window(int agents, double tag) {
  serving::WindowInput in;
  in.observed.assign(agents, std::vector<Point2>{{tag, 0.0}});
  return in;
}

// Records every batch (windows and agents) and answers each window with one
// sample whose first point is the window's tag.
struct FakeCompute {
  absl::Mutex mu;
  std::vector<std::pair<int, int>> batches ABSL_GUARDED_BY(mu);
  std::vector<std::thread::id> threads ABSL_GUARDED_BY(mu);  // per call
  std::atomic<int> calls{0};
  std::atomic<int> computing{0};      // calls running now
  std::atomic<int> max_computing{0};  // most calls ever running at once
  absl::Notification* gate = nullptr;  // compute blocks until notified

  BatchComputeFn Fn() {
    return [this](absl::Span<const serving::WindowInput* const> windows,
                  serving::PredictTiming*)
               -> absl::StatusOr<std::vector<serving::WindowSamples>> {
      const int running = computing.fetch_add(1) + 1;
      int seen = max_computing.load();
      while (running > seen && !max_computing.compare_exchange_weak(seen, running)) {
      }
      {
        absl::MutexLock lock(&mu);
        threads.push_back(std::this_thread::get_id());
      }
      if (gate != nullptr) gate->WaitForNotification();
      int agents = 0;
      std::vector<serving::WindowSamples> out;
      for (const serving::WindowInput* w : windows) {
        agents += static_cast<int>(w->observed.size());
        out.push_back({{{w->observed[0][0]}}});
      }
      {
        absl::MutexLock lock(&mu);
        batches.emplace_back(static_cast<int>(windows.size()), agents);
      }
      calls.fetch_add(1);
      computing.fetch_sub(1);
      return out;
    };
  }
};

struct Result {
  absl::Notification done;
  absl::Status status;
  double tag = -1;
  BatchTiming timing;
};

BatchItem Item(int agents, double tag, Result* result,
               const void* group = nullptr,
               absl::Time deadline = absl::InfiniteFuture()) {
  BatchItem item;
  item.input = Window(agents, tag);
  item.group = group;
  item.deadline = deadline;
  item.done = [result](absl::StatusOr<serving::WindowSamples> samples,
                       BatchTiming timing) {
    result->status = samples.status();
    if (samples.ok()) result->tag = (*samples)[0][0][0].x;
    result->timing = timing;
    result->done.Notify();
  };
  return item;
}

TEST(BatcherTest, RejectsBadOptions) {
  FakeCompute fake;
  EXPECT_FALSE(Batcher::Create({.threads = 0}, fake.Fn()).ok());
  EXPECT_FALSE(Batcher::Create({.max_batch_agents = 0}, fake.Fn()).ok());
  EXPECT_FALSE(Batcher::Create({.max_queue = 0}, fake.Fn()).ok());
  EXPECT_FALSE(Batcher::Create({}, nullptr).ok());
}

TEST(BatcherTest, ConcurrentRequestsFormOneBatchAndEachGetsItsAnswer) {
  FakeCompute fake;
  // A long delay, so the batch is cut by max_batch_agents (4 x 2 agents).
  auto batcher = Batcher::Create({.max_batch_agents = 8,
                                  .max_queue_delay = absl::Seconds(30)},
                                 fake.Fn());
  ASSERT_TRUE(batcher.ok()) << batcher.status();
  std::vector<Result> results(4);
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      ASSERT_TRUE((*batcher)->Submit(Item(2, i, &results[i])).ok());
    });
  }
  for (auto& t : threads) t.join();
  for (int i = 0; i < 4; ++i) {
    results[i].done.WaitForNotification();
    ASSERT_TRUE(results[i].status.ok()) << results[i].status;
    EXPECT_EQ(results[i].tag, i);
    EXPECT_EQ(results[i].timing.batch_windows, 4);
    EXPECT_EQ(results[i].timing.batch_agents, 8);
  }
  absl::MutexLock lock(&fake.mu);
  ASSERT_EQ(fake.batches.size(), 1u);
  EXPECT_EQ(fake.batches[0], std::make_pair(4, 8));
}

TEST(BatcherTest, MaxBatchAgentsAndGroupsAreRespected) {
  FakeCompute fake;
  absl::Notification gate;
  fake.gate = &gate;
  auto batcher = Batcher::Create(
      {.max_batch_agents = 5, .max_queue_delay = absl::ZeroDuration()},
      fake.Fn());
  ASSERT_TRUE(batcher.ok());
  int group_a = 0, group_b = 0;
  // The first item starts a batch that blocks on the gate; the rest queue.
  std::vector<Result> results(8);
  ASSERT_TRUE((*batcher)->Submit(Item(1, 0, &results[0], &group_a)).ok());
  while ((*batcher)->QueueDepth() != 0) absl::SleepFor(absl::Milliseconds(1));
  for (int i = 1; i < 8; ++i) {
    ASSERT_TRUE((*batcher)
                    ->Submit(Item(2, i, &results[i],
                                  i % 2 == 0 ? &group_b : &group_a))
                    .ok());
  }
  gate.Notify();
  for (auto& r : results) {
    r.done.WaitForNotification();
    EXPECT_TRUE(r.status.ok());
  }
  absl::MutexLock lock(&fake.mu);
  int windows = 0;
  for (auto [w, agents] : fake.batches) {
    windows += w;
    EXPECT_LE(agents, 5);
  }
  EXPECT_EQ(windows, 8);
  // 1 + 4 windows of A (1 + 8 agents) and 3 of B (6 agents): at least 1 +
  // 2 + 2 batches.
  EXPECT_GE(fake.batches.size(), 5u);
}

TEST(BatcherTest, OversizedWindowFormsABatchOfItsOwn) {
  FakeCompute fake;
  auto batcher = Batcher::Create({.max_batch_agents = 2}, fake.Fn());
  ASSERT_TRUE(batcher.ok());
  Result r;
  ASSERT_TRUE((*batcher)->Submit(Item(7, 3, &r)).ok());
  r.done.WaitForNotification();
  EXPECT_TRUE(r.status.ok());
  EXPECT_EQ(r.timing.batch_agents, 7);
}

TEST(BatcherTest, FullQueueIsResourceExhausted) {
  FakeCompute fake;
  absl::Notification gate;
  fake.gate = &gate;
  auto batcher = Batcher::Create(
      {.max_queue_delay = absl::ZeroDuration(), .max_queue = 2}, fake.Fn());
  ASSERT_TRUE(batcher.ok());
  std::vector<Result> results(4);
  ASSERT_TRUE((*batcher)->Submit(Item(1, 0, &results[0])).ok());
  // Wait until the worker holds the first item inside compute.
  while ((*batcher)->QueueDepth() != 0) absl::SleepFor(absl::Milliseconds(1));
  ASSERT_TRUE((*batcher)->Submit(Item(1, 1, &results[1])).ok());
  ASSERT_TRUE((*batcher)->Submit(Item(1, 2, &results[2])).ok());
  const absl::Status full = (*batcher)->Submit(Item(1, 3, &results[3]));
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted) << full;
  EXPECT_EQ((*batcher)->QueueDepth(), 2);
  gate.Notify();
  for (int i = 0; i < 3; ++i) {
    results[i].done.WaitForNotification();
    EXPECT_TRUE(results[i].status.ok());
  }
  EXPECT_FALSE(results[3].done.HasBeenNotified());
}

TEST(BatcherTest, ExpiredDeadlineIsDroppedWithoutCompute) {
  FakeCompute fake;
  absl::Notification gate;
  fake.gate = &gate;
  std::atomic<int> expired{0};
  auto batcher = Batcher::Create(
      {.max_queue_delay = absl::ZeroDuration(),
       .on_expired = [&expired](int windows) { expired += windows; }},
      fake.Fn());
  ASSERT_TRUE(batcher.ok());
  Result first, late;
  ASSERT_TRUE((*batcher)->Submit(Item(1, 0, &first)).ok());
  while ((*batcher)->QueueDepth() != 0) absl::SleepFor(absl::Milliseconds(1));
  // Queued behind the blocked batch, with a deadline that passes meanwhile.
  ASSERT_TRUE((*batcher)
                  ->Submit(Item(1, 1, &late, nullptr,
                                absl::Now() + absl::Milliseconds(20)))
                  .ok());
  absl::SleepFor(absl::Milliseconds(40));
  gate.Notify();
  first.done.WaitForNotification();
  late.done.WaitForNotification();
  EXPECT_TRUE(first.status.ok());
  EXPECT_EQ(late.status.code(), absl::StatusCode::kDeadlineExceeded)
      << late.status;
  (*batcher)->Shutdown();
  EXPECT_EQ(fake.calls.load(), 1);  // only the first window was computed
  EXPECT_EQ(expired.load(), 1);

  Result past;
  auto batcher2 = Batcher::Create(
      {.on_expired = [&expired](int windows) { expired += windows; }},
      fake.Fn());
  EXPECT_EQ((*batcher2)
                ->Submit(Item(1, 2, &past, nullptr,
                              absl::Now() - absl::Seconds(1)))
                .code(),
            absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(expired.load(), 2);
}

TEST(BatcherTest, ShutdownDrainsQueuedWorkAndRefusesNew) {
  FakeCompute fake;
  // A delay far longer than the test: only Shutdown makes the batch run.
  auto batcher = Batcher::Create({.max_queue_delay = absl::Seconds(60)},
                                 fake.Fn());
  ASSERT_TRUE(batcher.ok());
  std::vector<Result> results(3);
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE((*batcher)->Submit(Item(1, i, &results[i])).ok());
  (*batcher)->Shutdown();
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(results[i].done.HasBeenNotified());
    EXPECT_TRUE(results[i].status.ok());
    EXPECT_EQ(results[i].tag, i);
  }
  Result after;
  EXPECT_EQ((*batcher)->Submit(Item(1, 9, &after)).code(),
            absl::StatusCode::kUnavailable);
}

TEST(BatcherTest, NoBatchingComputesOneWindowAtATime) {
  FakeCompute fake;
  absl::Notification gate;
  fake.gate = &gate;
  auto batcher = Batcher::Create({.batching = false}, fake.Fn());
  ASSERT_TRUE(batcher.ok());
  std::vector<Result> results(5);
  for (int i = 0; i < 5; ++i)
    ASSERT_TRUE((*batcher)->Submit(Item(1, i, &results[i])).ok());
  gate.Notify();
  for (auto& r : results) r.done.WaitForNotification();
  absl::MutexLock lock(&fake.mu);
  EXPECT_EQ(fake.batches.size(), 5u);
  for (auto [w, a] : fake.batches) EXPECT_EQ(w, 1);
}

TEST(BatcherTest, ComputeErrorReachesEveryItemOfTheBatch) {
  auto batcher = Batcher::Create(
      {.max_batch_agents = 2, .max_queue_delay = absl::Seconds(30)},
      [](absl::Span<const serving::WindowInput* const>, serving::PredictTiming*)
          -> absl::StatusOr<std::vector<serving::WindowSamples>> {
        return absl::InternalError("boom");
      });
  ASSERT_TRUE(batcher.ok());
  Result a, b;
  ASSERT_TRUE((*batcher)->Submit(Item(1, 0, &a)).ok());
  ASSERT_TRUE((*batcher)->Submit(Item(1, 1, &b)).ok());
  a.done.WaitForNotification();
  b.done.WaitForNotification();
  EXPECT_EQ(a.status.code(), absl::StatusCode::kInternal);
  EXPECT_EQ(b.status.code(), absl::StatusCode::kInternal);
}

TEST(BatcherTest, InlineComputeRunsALoneItemOnTheCallersThread) {
  FakeCompute fake;
  auto batcher = Batcher::Create({.compute_inline = true}, fake.Fn());
  ASSERT_TRUE(batcher.ok());
  Result r;
  ASSERT_TRUE((*batcher)->Submit(Item(3, 7, &r)).ok());
  // Answered before Submit returned, on this thread.
  ASSERT_TRUE(r.done.HasBeenNotified());
  EXPECT_TRUE(r.status.ok());
  EXPECT_EQ(r.tag, 7);
  EXPECT_TRUE(r.timing.computed_inline);
  EXPECT_EQ(r.timing.batch_agents, 3);
  EXPECT_EQ((*batcher)->InlineComputed(), 1);
  absl::MutexLock lock(&fake.mu);
  ASSERT_EQ(fake.threads.size(), 1u);
  EXPECT_EQ(fake.threads[0], std::this_thread::get_id());
}

TEST(BatcherTest, InlineComputeHoldsTheSlotSoQueuedWorkWaitsAndBatches) {
  FakeCompute fake;
  absl::Notification gate;
  fake.gate = &gate;
  auto batcher = Batcher::Create({.compute_inline = true}, fake.Fn());
  ASSERT_TRUE(batcher.ok());
  Result first;
  std::thread caller(
      [&] { ASSERT_TRUE((*batcher)->Submit(Item(1, 0, &first)).ok()); });
  while (fake.computing.load() == 0) absl::SleepFor(absl::Milliseconds(1));
  // The only slot is busy inline: these queue, and the worker may not
  // start them beside it.
  std::vector<Result> rest(3);
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE((*batcher)->Submit(Item(2, i + 1, &rest[i])).ok());
  absl::SleepFor(absl::Milliseconds(20));
  EXPECT_EQ((*batcher)->QueueDepth(), 3);
  EXPECT_EQ(fake.calls.load(), 0);
  gate.Notify();
  caller.join();
  for (int i = 0; i < 3; ++i) {
    rest[i].done.WaitForNotification();
    EXPECT_TRUE(rest[i].status.ok());
    EXPECT_EQ(rest[i].tag, i + 1);
    EXPECT_FALSE(rest[i].timing.computed_inline);
    // Queued together, computed together.
    EXPECT_EQ(rest[i].timing.batch_windows, 3);
  }
  EXPECT_EQ(fake.max_computing.load(), 1);
  EXPECT_EQ((*batcher)->InlineComputed(), 1);
}

TEST(BatcherTest, NoInlineComputeWhenTheBatcherWaitsToFillBatches) {
  FakeCompute fake;
  auto batcher = Batcher::Create(
      {.max_queue_delay = absl::Milliseconds(1), .compute_inline = true},
      fake.Fn());
  ASSERT_TRUE(batcher.ok());
  Result r;
  ASSERT_TRUE((*batcher)->Submit(Item(1, 5, &r)).ok());
  r.done.WaitForNotification();
  EXPECT_TRUE(r.status.ok());
  EXPECT_FALSE(r.timing.computed_inline);
  EXPECT_EQ((*batcher)->InlineComputed(), 0);
}

TEST(BatcherTest, ShutdownWaitsForAnInlineCompute) {
  FakeCompute fake;
  absl::Notification gate;
  fake.gate = &gate;
  auto batcher = Batcher::Create({.compute_inline = true}, fake.Fn());
  ASSERT_TRUE(batcher.ok());
  Result r;
  std::thread caller(
      [&] { ASSERT_TRUE((*batcher)->Submit(Item(1, 0, &r)).ok()); });
  while (fake.computing.load() == 0) absl::SleepFor(absl::Milliseconds(1));
  absl::Notification shut;
  std::thread stopper([&] {
    (*batcher)->Shutdown();
    shut.Notify();
  });
  absl::SleepFor(absl::Milliseconds(20));
  EXPECT_FALSE(shut.HasBeenNotified());
  gate.Notify();
  stopper.join();
  caller.join();
  EXPECT_TRUE(r.done.HasBeenNotified());
}

}  // namespace
}  // namespace dcm::server
