#include "mic0.hpp"

#include <algorithm>
#include <cmath>
#include <thread>

#include "dispatch.hpp"

namespace flipcore {
namespace {

constexpr double kMicSafety = 0.25;  // sigma: fall back to the plain diagonal below this

// z = M^-1 r with M = (L D^-1/2)(L D^-1/2)^T, on the unknowns [begin, end) of
// one pipeline stage. Uncoupled neighbours point at the zero sentinel (precon,
// w and z are 0 there); w holds the forward result (A z of the previous
// application is read by the update of a stage before its sweep overwrites it).
// Inlined into precondition_part, so that its target clones (dispatch.hpp)
// compile the sweeps and the update loop for their CPU.
template <bool Update>
[[gnu::always_inline]] inline void forward_sweep_impl(PoissonWorkspace& ws, std::size_t begin, std::size_t end, CgUpdate u) {
  const std::int32_t* nb = ws.neighbours.data();
  const double* precon = ws.precon.data();
  if (Update) apply_cg_update(ws, u, begin, end);
  const double* r = ws.r.data();
  double* w = ws.w.data();
  for (std::size_t i = begin; i < end; ++i) {
    const std::int32_t* k = nb + 6 * i;
    w[i] = (r[i] + precon[k[0]] * w[k[0]] + precon[k[2]] * w[k[2]] + precon[k[4]] * w[k[4]]) * precon[i];
  }
}

[[gnu::always_inline]] inline void forward_sweep(PoissonWorkspace& ws, std::size_t begin, std::size_t end,
                                                 const CgUpdate* update) {
  if (update) forward_sweep_impl<true>(ws, begin, end, *update);
  else forward_sweep_impl<false>(ws, begin, end, CgUpdate{});
}

[[gnu::always_inline]] inline void backward_sweep(PoissonWorkspace& ws, std::size_t begin, std::size_t end) {
  const std::int32_t* nb = ws.neighbours.data();
  const double* precon = ws.precon.data();
  const double* q = ws.w.data();
  double* z = ws.z.data();
  for (std::size_t i = end; i-- > begin;) {
    const std::int32_t* k = nb + 6 * i;
    z[i] = (q[i] + precon[i] * (z[k[1]] + z[k[3]] + z[k[5]])) * precon[i];
  }
}

// Spins (then yields: the machine may be shared) until `counter` reaches `target`.
void wait_for(const std::atomic<long>& counter, long target) {
  for (int spins = 0; counter.load(std::memory_order_acquire) < target; ++spins)
    if (spins > 64) std::this_thread::yield();
}

}  // namespace

void build_incomplete_cholesky(PoissonWorkspace& ws, double tau) {
  const std::size_t count = ws.cells.size();
  for (std::size_t i = 0; i < count; ++i) {
    double e = ws.diagonal[i];
    for (int a = 0; a < 3; ++a) {
      const std::int32_t n = ws.neighbours[6 * i + 2 * a];
      if (std::size_t(n) == count) continue;
      const double pn2 = ws.precon[std::size_t(n)] * ws.precon[std::size_t(n)];
      int others = 0;  // couplings of n towards its upper neighbours along the other axes
      for (int b = 0; b < 3; ++b)
        if (b != a && ws.coupled(std::size_t(n), b, 1)) ++others;
      e -= pn2 * (1.0 + tau * others);
    }
    if (e < kMicSafety * ws.diagonal[i]) e = ws.diagonal[i];
    ws.precon[i] = 1.0 / std::sqrt(e);
  }
}

// Splits the box's y rows into `parts` bands of about equal unknown counts and
// records the compact range of every (z plane, band): band t of plane k needs
// only band t-1 of plane k and its own band of plane k-1 (the -x, -y, -z
// neighbours), so part t sweeps plane k once part t-1 has, a pipeline that
// evaluates every unknown exactly as the one-thread sweep does.
void plan_sweeps(PoissonWorkspace& ws, int parts) {
  const Dims& d = ws.dims;
  const std::size_t m = ws.cells.size();
  ws.part_rows.assign(std::size_t(parts) + 1, d.ny);
  ws.part_rows[0] = 0;
  // Unknowns per y row, summed over the planes, then cut at the cumulative quantiles.
  ws.row_unknowns.assign(std::size_t(d.ny), 0);
  for (std::size_t n = 0; n < m; ++n) ++ws.row_unknowns[(ws.cells[n] / std::size_t(d.nx)) % std::size_t(d.ny)];
  double running = 0.0;
  int part = 1;
  for (int j = 0; j < d.ny && part < parts; ++j) {
    running += ws.row_unknowns[std::size_t(j)];
    while (part < parts && running >= double(m) * part / parts) ws.part_rows[std::size_t(part++)] = j + 1;
  }
  ws.sweep_bounds.resize(std::size_t(d.nz) * parts + 1);
  const std::size_t row = std::size_t(d.nx), plane = row * std::size_t(d.ny);
  for (int k = 0; k < d.nz; ++k)
    for (int t = 0; t < parts; ++t) {
      const std::uint32_t first = std::uint32_t(plane * k + row * std::size_t(ws.part_rows[std::size_t(t)]));
      ws.sweep_bounds[std::size_t(k) * parts + t] =
          std::uint32_t(std::lower_bound(ws.cells.begin(), ws.cells.end(), first) - ws.cells.begin());
    }
  ws.sweep_bounds.back() = std::uint32_t(m);
  if (ws.progress_parts != parts) {
    ws.progress.reset(new PoissonWorkspace::Progress[std::size_t(2 * parts)]);
    ws.progress_parts = parts;
  }
  for (int t = 0; t < 2 * parts; ++t) ws.progress[std::size_t(t)].planes.store(0, std::memory_order_relaxed);
}

// Part `t` of the `sweep`-th preconditioner application (counted from 0).
FLIPBENCH_KERNEL void precondition_part(PoissonWorkspace& ws, int t, int parts, long sweep,
                                        const CgUpdate* update) {
  const int nz = ws.dims.nz;
  const std::uint32_t* bound = ws.sweep_bounds.data();
  std::atomic<long>& forward = ws.progress[std::size_t(t)].planes;
  std::atomic<long>& backward = ws.progress[std::size_t(parts + t)].planes;
  const long done_before = sweep * nz;
  for (int k = 0; k < nz; ++k) {
    if (t > 0) wait_for(ws.progress[std::size_t(t - 1)].planes, done_before + k + 1);
    const std::size_t at = std::size_t(k) * parts + t;
    forward_sweep(ws, bound[at], bound[at + 1], update);
    forward.store(done_before + k + 1, std::memory_order_release);
  }
  for (int k = nz; k-- > 0;) {
    if (t + 1 < parts) wait_for(ws.progress[std::size_t(parts + t + 1)].planes, done_before + (nz - k));
    const std::size_t at = std::size_t(k) * parts + t;
    backward_sweep(ws, bound[at], bound[at + 1]);
    backward.store(done_before + (nz - k), std::memory_order_release);
  }
}

}  // namespace flipcore
