// A fixed pool of worker threads for data-parallel kernels: run(n, task) calls task(0..n-1),
// spread over the workers and the calling thread, and returns when all calls are done.
// Started once and reused, so a per-frame kernel pays a wake-up, not a thread start.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <type_traits>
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

    // task(i) must not throw. Not reentrant: one run() at a time per pool. Takes the callable
    // by reference and type-erases it by hand, so that a run allocates nothing.
    template <typename Task>
    void run(int tasks, Task&& task) {
        using Callable = std::remove_reference_t<Task>;
        run_erased(tasks, [](void* context, int index) { (*static_cast<Callable*>(context))(index); },
                   static_cast<void*>(&task));
    }

private:
    using Erased = void (*)(void*, int);
    void run_erased(int tasks, Erased function, void* context);
    void worker_loop();
    void drain();

    std::vector<std::thread> workers_;
    std::mutex mutex_;
    std::condition_variable wake_;
    std::condition_variable done_;
    Erased function_ = nullptr;
    void* context_ = nullptr;
    int tasks_ = 0;
    int next_task_ = 0;
    int unfinished_ = 0;
    unsigned long generation_ = 0;
    bool stopping_ = false;
    // Lock-free mirrors of generation_ and unfinished_ for the short spins before sleeping.
    std::atomic<unsigned long> published_{0};
    std::atomic<int> remaining_{0};
};

}  // namespace mutualmocap
