// A fixed pool of worker threads for data-parallel kernels: run(n, task) calls task(0..n-1),
// spread over the workers and the calling thread, and returns when all calls are done.
// Started once and reused, so a per-frame kernel pays a wake-up, not a thread start.
#pragma once

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace mutualmocap {

class ThreadPool {
public:
    // threads counts the calling thread: threads = 1 runs everything inline, with no workers.
    explicit ThreadPool(int threads);
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    int threads() const { return static_cast<int>(workers_.size()) + 1; }

    // task must not throw. Not reentrant: one run() at a time per pool.
    void run(int tasks, const std::function<void(int)>& task);

private:
    void worker_loop();
    void drain();

    std::vector<std::thread> workers_;
    std::mutex mutex_;
    std::condition_variable wake_;
    std::condition_variable done_;
    const std::function<void(int)>* task_ = nullptr;
    int tasks_ = 0;
    int next_task_ = 0;
    int unfinished_ = 0;
    unsigned long generation_ = 0;
    bool stopping_ = false;
};

}  // namespace mutualmocap
