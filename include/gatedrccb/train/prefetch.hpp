#pragma once
// The trainer's data loader (docs/TRAINING.md, "Data"): batches made ahead of the training step on worker threads.
//   BatchPrefetcher(frames, cfg, position, workers, ahead)
//   next() -> TrainBatch   the batch of `cfg.data.batch` samples at the current position; the position then
//                          advances by cfg.data.batch
//   position()             the consumed position: the first sample of the batch next() returns next
// A batch is a pure function of its position (make_train_batch: the frame order and every sample's randomness are
// drawn from the run's seed and the sample's position, train_data.hpp), so loading ahead changes no result and
// needs no state of its own in a checkpoint: the trainer saves the consumed position, and a resumed run starts a
// new prefetcher there. Batches come back in position order whatever the worker count.
//
// workers = 0 (or ahead = 0): no thread, next() makes the batch on the calling thread. Otherwise `workers` threads
// take the positions in order and build up to `ahead` batches beyond the one being consumed; each worker runs its
// parallel_for calls serially (SerialThreadScope), so the loader never starts OpenMP teams of its own beside the
// training thread's. An error while making a batch (a corrupt file, a frame of the wrong size) is thrown by the
// next() that asks for that batch, as gatedrccb::Error with the loader's message; the destructor stops and joins
// the workers (batches made but not consumed are dropped).
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <map>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../core/parallel.hpp"
#include "run_config.hpp"
#include "train_data.hpp"

namespace gatedrccb::train {

class BatchPrefetcher {
 public:
  BatchPrefetcher(const TrainFrames& frames, const RunConfig& cfg, int64_t position, int64_t workers, int64_t ahead)
      : frames_(frames), cfg_(cfg), batch_(cfg.data.batch), consumed_(position), next_task_(position) {
    check(batch_ >= 1 && position >= 0 && workers >= 0 && ahead >= 0, "BatchPrefetcher", "needs batch >= 1, ",
          "position >= 0, workers >= 0 and ahead >= 0; got ", batch_, ", ", position, ", ", workers, ", ", ahead);
    ahead_ = ahead;
    if (workers == 0 || ahead == 0) return;
    for (int64_t i = 0; i < workers; ++i) threads_.emplace_back([this] { work(); });
  }
  ~BatchPrefetcher() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_) t.join();
  }
  BatchPrefetcher(const BatchPrefetcher&) = delete;
  BatchPrefetcher& operator=(const BatchPrefetcher&) = delete;

  int64_t position() const { return consumed_; }

  TrainBatch next() {
    const int64_t pos = consumed_;
    if (threads_.empty()) {
      TrainBatch b = make_train_batch(frames_, cfg_, pos, batch_);
      consumed_ += batch_;
      return b;
    }
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return done_.count(pos) != 0; });
    Slot s = std::move(done_[pos]);
    done_.erase(pos);
    consumed_ += batch_;
    lock.unlock();
    cv_.notify_all();  // a worker may wait for room
    if (s.error) std::rethrow_exception(s.error);
    return std::move(s.batch);
  }

 private:
  struct Slot {
    TrainBatch batch;
    std::exception_ptr error;
  };

  void work() {
    SerialThreadScope serial;
    for (;;) {
      int64_t pos = 0;
      {
        std::unique_lock<std::mutex> lock(mu_);
        // Room: at most `ahead` batches beyond the one the consumer takes next.
        cv_.wait(lock, [&] { return stop_ || next_task_ <= consumed_ + ahead_ * batch_; });
        if (stop_) return;
        pos = next_task_;
        next_task_ += batch_;
      }
      Slot s;
      try {
        s.batch = make_train_batch(frames_, cfg_, pos, batch_);
      } catch (...) {
        s.error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mu_);
        done_.emplace(pos, std::move(s));
      }
      cv_.notify_all();
    }
  }

  const TrainFrames& frames_;
  const RunConfig cfg_;
  const int64_t batch_;
  int64_t ahead_ = 0;
  int64_t consumed_;   // written by the consumer under mu_ (read by workers under mu_)
  int64_t next_task_;  // the next position a worker takes
  bool stop_ = false;
  std::map<int64_t, Slot> done_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::thread> threads_;
};

}  // namespace gatedrccb::train
