#pragma once
// OpenMP helpers whose results do not depend on the thread count: reductions
// sum fixed-size blocks and combine the block results in order.
#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "spin_barrier.hpp"

namespace flipcore {

constexpr std::size_t kReductionBlock = 4096;

// Loops shorter than `min_parallel` run on the calling thread: a parallel region
// costs a barrier, which is dear on a busy 2-core machine.
constexpr std::size_t kMinParallelItems = 65536;

// The calling thread's index and its team's size (0 and 1 outside a parallel region).
inline int thread_index() {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}

inline int team_size() {
#ifdef _OPENMP
  return omp_get_num_threads();
#else
  return 1;
#endif
}

// The calling thread's equal share [first, second) of n items. Inside one
// parallel region every call with the same n gives a thread the same rows, so
// a thread may read back what it wrote in an earlier loop without a barrier.
inline std::pair<std::size_t, std::size_t> thread_share(std::size_t n) {
  const std::size_t t = std::size_t(thread_index()), team = std::size_t(team_size());
  return {n * t / team, n * (t + 1) / team};
}

// Whether a stage runs its loops in one parallel region: only with work enough
// to pay for waking the other threads.
inline bool worth_a_region(int threads, std::size_t items) { return threads > 1 && items >= kMinParallelItems; }

// The barrier of a stage's own parallel region, made before the region for
// the team it asks for: a SpinBarrier (spins, then yields) rather than an
// OpenMP barrier, which under OMP_WAIT_POLICY=passive sleeps in the kernel and
// costs tens of microseconds to wake on an idle machine. A team of another
// size (a thread limit, a nested region) waits at an OpenMP barrier instead.
class StageTeam {
 public:
  explicit StageTeam(int threads) { barrier_.set_parts(threads); }
  void wait() {
    if (team_size() == barrier_.parts()) {
      barrier_.wait();
    } else {
#pragma omp barrier
    }
  }

 private:
  SpinBarrier barrier_;
};

// Worksharing loops for a stage's own parallel region (outside one they run
// serially): the team shares [0, n) in dynamic chunks, 16 per thread, and
// waits at `team`'s barrier unless `nowait`. Each iteration's result must not
// depend on which thread runs it.
template <typename Body>
void team_for_nowait(std::size_t n, Body body) {
  const long count = static_cast<long>(n);
  const long chunk = std::max(1L, count / (16L * team_size()));
#pragma omp for schedule(dynamic, chunk) nowait
  for (long i = 0; i < count; ++i) body(static_cast<std::size_t>(i));
}

template <typename Body>
void team_for(std::size_t n, StageTeam& team, Body body) {
  team_for_nowait(n, body);
  team.wait();
}

// Dynamic chunks (16 per thread): on a shared machine a descheduled thread then
// holds back one chunk, not half the loop. Iterations are independent, so the
// result does not depend on which thread runs which chunk.
template <typename Body>
void parallel_for(std::size_t n, int threads, Body body, std::size_t min_parallel = kMinParallelItems) {
  const long count = static_cast<long>(n);
  const bool parallel = threads > 1 && n >= min_parallel;
  const long chunk = std::max(1L, count / (16L * std::max(1, threads)));
#pragma omp parallel for num_threads(threads) schedule(dynamic, chunk) if (parallel)
  for (long i = 0; i < count; ++i) body(static_cast<std::size_t>(i));
}

// Loops over the z planes of a grid with `plane_items` items per plane.
template <typename Body>
void parallel_planes(int planes, std::size_t plane_items, int threads, Body body) {
  const std::size_t min_planes = std::max<std::size_t>(2, kMinParallelItems / std::max<std::size_t>(1, plane_items));
  parallel_for(std::size_t(planes), threads, [&](std::size_t k) { body(int(k)); }, min_planes);
}

// Per-block partial results of the reductions below, kept per calling thread
// so that a step does not allocate once it has seen its largest reduction.
inline std::vector<double>& reduction_partials() {
  thread_local std::vector<double> partial;
  return partial;
}

inline std::vector<double>& reduction_scratch(std::size_t blocks) {
  std::vector<double>& partial = reduction_partials();
  partial.assign(blocks, 0.0);
  return partial;
}

// Room on the calling thread for reductions of up to `items` items (8 B per
// block of 4096), so that no reduction inside a step allocates when it is the
// largest one so far (tests/allocation_test.cpp).
inline void reserve_reduction_scratch(std::size_t items) {
  reduction_partials().reserve(items / kReductionBlock + 1);
}

// Sum of term(i) over [0, n), bit-identical for any thread count.
template <typename Term>
double deterministic_sum(std::size_t n, int threads, Term term) {
  const std::size_t blocks = (n + kReductionBlock - 1) / kReductionBlock;
  std::vector<double>& partial = reduction_scratch(blocks);
  const long block_count = static_cast<long>(blocks);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1) if (block_count > 1 && threads > 1)
  for (long b = 0; b < block_count; ++b) {
    const std::size_t begin = std::size_t(b) * kReductionBlock;
    const std::size_t end = std::min(n, begin + kReductionBlock);
    double s = 0.0;
    for (std::size_t i = begin; i < end; ++i) s += term(i);
    partial[std::size_t(b)] = s;
  }
  double total = 0.0;
  for (double p : partial) total += p;
  return total;
}

// The larger of m and t; NaN once either is NaN, so a broken state is noticed
// whatever follows it (`!(t <= m) ? t : m` alone would let the next value replace a NaN m).
inline double max_keeping_nan(double m, double t) {
  if (m != m) return m;
  return t <= m ? m : t;
}

template <typename Term>
double parallel_max(std::size_t n, int threads, Term term) {
  const std::size_t blocks = (n + kReductionBlock - 1) / kReductionBlock;
  std::vector<double>& partial = reduction_scratch(blocks);
  const long block_count = static_cast<long>(blocks);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1) if (block_count > 1 && threads > 1)
  for (long b = 0; b < block_count; ++b) {
    const std::size_t begin = std::size_t(b) * kReductionBlock;
    const std::size_t end = std::min(n, begin + kReductionBlock);
    double m = 0.0;
    for (std::size_t i = begin; i < end; ++i) m = max_keeping_nan(m, term(i));
    partial[std::size_t(b)] = m;
  }
  double result = 0.0;
  for (double p : partial) result = max_keeping_nan(result, p);
  return result;
}

}  // namespace flipcore
