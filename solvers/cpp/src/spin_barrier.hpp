#pragma once
// A barrier for the threads of one Poisson solve that spins briefly, then
// yields: it does not sleep in the kernel as an OpenMP barrier does under
// OMP_WAIT_POLICY=passive, which costs more than a small solve's iteration.
#include <atomic>
#include <thread>

namespace flipcore {

class SpinBarrier {
 public:
  // Before the threads use it (the team size is known inside the region).
  void set_parts(int parts) { parts_ = parts; }
  int parts() const { return parts_; }
  void wait() {
    if (parts_ == 1) return;
    const long generation = generation_.load(std::memory_order_acquire);
    if (arrived_.fetch_add(1, std::memory_order_acq_rel) + 1 == parts_) {
      arrived_.store(0, std::memory_order_relaxed);
      generation_.fetch_add(1, std::memory_order_release);
      return;
    }
    for (int spins = 0; generation_.load(std::memory_order_acquire) == generation; ++spins)
      if (spins > 256) std::this_thread::yield();
  }

 private:
  int parts_ = 1;
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<long> generation_{0};
};

}  // namespace flipcore
