#include "mutualmocap/thread_pool.hpp"

#include <chrono>

namespace mutualmocap {

namespace {

// A frame's kernels come in quick succession and waking a thread from a condition variable
// costs tens of microseconds (as much as a kernel at 320x240), so a waiting thread first spins
// this long on the lock-free mirror. 200 µs covers the gap between a frame's runs and between
// frames corrected back to back (a recording, a benchmark) with a Python caller in between;
// OpenMP runtimes spin for comparable or longer times (libgomp about 0.3 ms, Intel's 200 ms).
constexpr std::chrono::microseconds kSpin{200};

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#else
    std::this_thread::yield();
#endif
}

template <typename Done>
void spin_until(Done done) {
    const auto until = std::chrono::steady_clock::now() + kSpin;
    for (int i = 0; !done(); ++i) {
        cpu_relax();
        if ((i & 63) == 63 && std::chrono::steady_clock::now() > until) return;
    }
}

}  // namespace

ThreadPool::ThreadPool(int threads) {
    for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { worker_loop(); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        stopping_ = true;
    }
    wake_.notify_all();
    for (auto& worker : workers_) worker.join();
}

void ThreadPool::run_erased(int tasks, Erased function, void* context) {
    if (tasks <= 0) return;
    if (workers_.empty() || tasks == 1) {
        for (int i = 0; i < tasks; ++i) function(context, i);
        return;
    }
    {
        std::lock_guard<std::mutex> lock(mutex_);
        function_ = function;
        context_ = context;
        tasks_ = tasks;
        next_task_ = 0;
        unfinished_ = tasks;
        remaining_.store(tasks, std::memory_order_release);
        ++generation_;
        published_.store(generation_, std::memory_order_release);
    }
    wake_.notify_all();
    drain();
    spin_until([this] { return remaining_.load(std::memory_order_acquire) == 0; });
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [this] { return unfinished_ == 0; });
    function_ = nullptr;
}

// Takes tasks of the current run until none is left; called by workers and by run()'s caller.
void ThreadPool::drain() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (function_ != nullptr && next_task_ < tasks_) {
        const int index = next_task_++;
        const Erased function = function_;
        void* const context = context_;
        lock.unlock();
        function(context, index);
        lock.lock();
        remaining_.store(--unfinished_, std::memory_order_release);
        if (unfinished_ == 0) done_.notify_all();
    }
}

void ThreadPool::worker_loop() {
    unsigned long seen = 0;
    for (;;) {
        // A worker that ran out of tasks first waits for the run to end (its caller may still
        // be busy with the last task), so that its spin for the next run starts from there.
        while (seen != 0 && remaining_.load(std::memory_order_acquire) != 0 &&
               published_.load(std::memory_order_acquire) == seen) {
            cpu_relax();
        }
        spin_until([&] { return published_.load(std::memory_order_acquire) != seen; });
        {
            std::unique_lock<std::mutex> lock(mutex_);
            wake_.wait(lock, [&] { return stopping_ || generation_ != seen; });
            if (stopping_) return;
            seen = generation_;
        }
        drain();
    }
}

}  // namespace mutualmocap
