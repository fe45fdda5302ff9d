#pragma once
// The MIC(0) / IC(0) preconditioner of the CG solve (poisson.cpp): the
// incomplete Cholesky factor of a finalized workspace and its application,
// z = M^-1 r, as forward and backward sweeps that evaluate every unknown
// exactly as the sweeps in index order do, but in another order: box rows
// (fixed y, z) of a block of kSweepLanes planes swept as a skewed wavefront,
// the independent rows of a step interleaved so that the core overlaps their
// latency chains, and with several threads each sweeping its band of y rows
// so, pipelined behind the band below (forward) or above (backward).
#include "poisson.hpp"

namespace flipcore {

constexpr double kMicTau = 0.97;  // docs/method.md (0: plain IC(0))

// The sweeps interleave up to this many independent rows, one per plane of a
// block (PoissonWorkspace::sweep_groups, planned by plan_sweeps; 2, 3, 6 and
// 8 measured slower on a 25^3 box).
constexpr int kSweepLanes = 4;

// ws.precon = 1 / sqrt(e) of the modified incomplete Cholesky factor with
// modification tau (0: IC(0)). `split_row` >= 0 (mic0_blocks): the
// y-couplings between rows split_row - 1 and split_row count as absent, so the
// factor is block-diagonal over the two y bands (the matrix is unchanged).
void build_incomplete_cholesky(PoissonWorkspace& ws, double tau, int split_row = -1);

// The same factor (split_row -1), bit for bit, after plan_sweeps: the rows in
// the sweep schedule's order, a group's rows interleaved (each unknown's 1 /
// sqrt waits on its -x neighbour's, a latency chain like the sweeps').
void build_incomplete_cholesky_interleaved(PoissonWorkspace& ws, double tau);

// mic0_blocks: the first y row of the second band, where the unknowns summed
// over the planes reach half (the quantile rule that split_bands, mic0.cpp,
// applies for 2 parts, but without its clamp to at most ny - 1 rows; from the
// system alone, never from the thread count), and each plane's compact bounds
// of the rows around it (ws.block_bounds). Once per solve, before
// build_incomplete_cholesky.
int plan_blocks(PoissonWorkspace& ws);

// The sweep schedule of `parts` threads (one band of y rows each, about equal
// unknown counts) and their progress counters; once per solve, before the
// first precondition_part.
void plan_sweeps(PoissonWorkspace& ws, int parts);

// The hand-over between the parts of the pipelined sweeps (precondition_part;
// tests/sweep_schedule_test.cpp checks it against the couplings). Each part
// counts the wavefront steps it has swept, forward and backward apart, from
// base(sweep, block) on in each block: `stride` exceeds a block's h + lanes - 1
// steps, so the counts only grow, across blocks and applications too. A wait
// target of 0 means no wait.
struct SweepHandover {
  long blocks, stride;
  explicit SweepHandover(const Dims& d) : blocks((d.nz + kSweepLanes - 1) / kSweepLanes), stride(d.ny + kSweepLanes) {}
  long base(long sweep, long block) const { return (sweep * blocks + block) * stride; }
  // Forward, blocks in order: a part's count after step `step` of `block`.
  long forward_count(long sweep, long block, int step) const { return base(sweep, block) + step + 1; }
  // Forward, before step `step` of a block of `lanes` planes: the count the
  // part below (h_below rows; 0: none) must have reached. Step `step` < lanes
  // sweeps the band's first row of plane k0 + step, which reads the last row
  // of the band below in that plane: its part's step h_below - 1 + step.
  long forward_wait(long sweep, long block, int step, int lanes, int h_below) const {
    return h_below > 0 && step < lanes ? base(sweep, block) + h_below + step : 0;
  }
  // Backward, the `back`-th block from the last, each block's `steps` steps
  // from the last: a part's count after step `step`.
  long backward_count(long sweep, long back, int steps, int step) const { return base(sweep, back) + (steps - step); }
  // Backward, before step `step` of a band of h rows in a block of `lanes`
  // planes: the count the part above (h_above rows; 0: none) must have
  // reached. The band's last row of plane k0 + b (step h - 1 + b) reads the
  // first row of the band above: its part's step b, the
  // (h_above + lanes - 1 - b)-th it sweeps in the block.
  long backward_wait(long sweep, long back, int step, int h, int lanes, int h_above) const {
    const int b = step - (h - 1);
    return h_above > 0 && b >= 0 && b < lanes ? base(sweep, back) + (h_above + lanes - 1) - b : 0;
  }
};

// One CG step on unknown i, fused into the sweep that first reads r[i]
// (poisson.cpp, Chronopoulos-Gear CG): s = z + beta s, q = w + beta q (= A s),
// x += alpha s, r -= alpha q.
struct CgUpdate {
  double alpha = 0.0, beta = 0.0;
};

// On the unknowns [begin, end), as one loop over the raw arrays (vectorised:
// the arrays are distinct). The MIC(0) forward sweep runs it over all
// unknowns before sweeping (one thread), over each row group just before
// sweeping it (several) or over each mic0_blocks stage; the multigrid and
// unpreconditioned solves over each thread's share.
[[gnu::always_inline]] inline void apply_cg_update(const CgUpdate& u, const double* __restrict z,
                                                   const double* __restrict w, double* __restrict s,
                                                   double* __restrict q, double* __restrict x, double* __restrict r,
                                                   std::size_t begin, std::size_t end) {
  for (std::size_t i = begin; i < end; ++i) {
    s[i] = z[i] + u.beta * s[i];
    q[i] = w[i] + u.beta * q[i];
    x[i] += u.alpha * s[i];
    r[i] -= u.alpha * q[i];
  }
}

[[gnu::always_inline]] inline void apply_cg_update(PoissonWorkspace& ws, const CgUpdate& u, std::size_t begin,
                                                   std::size_t end) {
  apply_cg_update(u, ws.z.data(), ws.w.data(), ws.s.data(), ws.q.data(), ws.xc.data(), ws.r.data(), begin, end);
}

// Part `t` of the `sweep`-th preconditioner application (counted from 0):
// applies `update` (if any) to each unknown of its part before reading its r,
// then writes ws.z (and ws.w as scratch). Its definition carries
// FLIPBENCH_KERNEL; declared plain here, a caller in another file calls the
// loader-resolved symbol (with the attribute GCC would reference the clones,
// which are local to mic0.cpp).
void precondition_part(PoissonWorkspace& ws, int t, int parts, long sweep, const CgUpdate* update);

// The mic0_blocks application on thread t of `parts`: the two bands are
// independent, so thread 0 sweeps band 0 and thread 1 band 1 (forward then
// backward) without waiting; one thread sweeps band 0, then band 1; threads
// beyond the second have nothing to sweep. Same bits on any team.
void precondition_blocks(PoissonWorkspace& ws, int t, int parts, const CgUpdate* update);

}  // namespace flipcore
