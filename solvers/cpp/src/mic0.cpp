#include "mic0.hpp"

#include <algorithm>
#include <cmath>
#include <thread>
#include <type_traits>

#include "dispatch.hpp"

namespace flipcore {
namespace {

constexpr double kMicSafety = 0.25;  // sigma: fall back to the plain diagonal below this

// z = M^-1 r with M = (L D^-1/2)(L D^-1/2)^T, one unknown at a time.
// Uncoupled neighbours point at the zero sentinel (precon, w and z are 0
// there); w holds the forward result (A z of the previous application is read
// by the CG update of an unknown before its sweep overwrites it). Inlined into
// precondition_part and precondition_blocks, so that their target clones
// (dispatch.hpp) compile the sweeps and the update loop for their CPU.
// Unknown i reads the results of its -x, -y, -z neighbours (forward) or +x,
// +y, +z neighbours (backward); through its x neighbour, computed just before
// it in index order, that is a chain of five dependent floating-point
// operations (mul, add, add, add, mul forward; add, add, mul, add, mul
// backward) plus a store-to-load forward per unknown. A sweep in index order
// waits on that latency (the core overlaps only about two consecutive rows by
// itself), so the sweeps run independent rows interleaved instead
// (forward_rows, plan_schedule).
// CutY (mic0_blocks, the rows next to the band boundary): the -y coupling
// (forward) or +y coupling (backward) counts as absent.
template <bool CutY = false>
[[gnu::always_inline]] inline void forward_one(const std::int32_t* __restrict nb, const double* __restrict precon,
                                               const double* __restrict r, double* w, std::size_t i) {
  const std::int32_t* k = nb + 6 * i;
  if (CutY) w[i] = (r[i] + precon[k[0]] * w[k[0]] + precon[k[4]] * w[k[4]]) * precon[i];
  else w[i] = (r[i] + precon[k[0]] * w[k[0]] + precon[k[2]] * w[k[2]] + precon[k[4]] * w[k[4]]) * precon[i];
}

template <bool CutY = false>
[[gnu::always_inline]] inline void backward_one(const std::int32_t* __restrict nb, const double* __restrict precon,
                                                const double* __restrict q, double* z, std::size_t i) {
  const std::int32_t* k = nb + 6 * i;
  if (CutY) z[i] = (q[i] + precon[i] * (z[k[1]] + z[k[5]])) * precon[i];
  else z[i] = (q[i] + precon[i] * (z[k[1]] + z[k[3]] + z[k[5]])) * precon[i];
}

// The forward sweep over the unknowns [begin, end) in index order (the
// rows of a mic0_blocks band).
template <bool Update, bool CutY = false>
[[gnu::always_inline]] inline void forward_sweep_impl(PoissonWorkspace& ws, std::size_t begin, std::size_t end, CgUpdate u) {
  if (Update) apply_cg_update(ws, u, begin, end);
  for (std::size_t i = begin; i < end; ++i)
    forward_one<CutY>(ws.neighbours.data(), ws.precon.data(), ws.r.data(), ws.w.data(), i);
}

template <bool CutY = false>
[[gnu::always_inline]] inline void forward_sweep(PoissonWorkspace& ws, std::size_t begin, std::size_t end,
                                                 const CgUpdate* update) {
  if (update) forward_sweep_impl<true, CutY>(ws, begin, end, *update);
  else forward_sweep_impl<false, CutY>(ws, begin, end, CgUpdate{});
}

template <bool CutY = false>
[[gnu::always_inline]] inline void backward_sweep(PoissonWorkspace& ws, std::size_t begin, std::size_t end) {
  for (std::size_t i = end; i-- > begin;)
    backward_one<CutY>(ws.neighbours.data(), ws.precon.data(), ws.w.data(), ws.z.data(), i);
}

// The length of the shortest of a group's G rows (`row`: G pairs begin, end).
template <int G>
[[gnu::always_inline]] inline std::size_t common_length(const std::uint32_t* row) {
  std::size_t common = row[1] - row[0];
  for (int g = 1; g < G; ++g) common = std::min<std::size_t>(common, row[2 * g + 1] - row[2 * g]);
  return common;
}

// f(std::integral_constant<int, G>) for a group of `count` <= Most rows, G =
// count (none: a wavefront step with no unknowns), so that every group size
// gets its own fully unrolled loops.
template <int Most, class F>
[[gnu::always_inline]] inline void for_group_size(std::uint32_t count, F&& f) {
  if constexpr (Most > 1)
    if (count < Most) return for_group_size<Most - 1>(count, f);
  if (count > 0) f(std::integral_constant<int, Most>{});
}

// One group of G mutually independent rows of the schedule (`row`: G pairs
// begin, end): the unknowns at offset e of every row are swept in turn, so the
// core works on G dependency chains at once, each row still in order; a row
// longer than the group's shortest finishes on its own. Every unknown is
// computed by the same expression from the same inputs as in the sequential
// sweep, so the bits cannot change. The x neighbour's result is carried in a
// register (`west`): a coupled -x neighbour of an unknown that is not its
// row's first is the unknown just before it (couplings join box neighbours,
// none leaves the box), so it is the previous value or the sentinel's 0. With
// Update the CG update runs over the group's rows first (their w still holds
// A z then).
template <int G, bool Update>
[[gnu::always_inline]] inline void forward_rows(PoissonWorkspace& ws, const std::uint32_t* row, CgUpdate u) {
  if (Update)
    for (int g = 0; g < G; ++g) apply_cg_update(ws, u, row[2 * g], row[2 * g + 1]);
  const std::int32_t* nb = ws.neighbours.data();
  const double* precon = ws.precon.data();
  const double* r = ws.r.data();
  double* w = ws.w.data();
  const std::size_t common = common_length<G>(row);
  const std::int32_t none = std::int32_t(ws.cells.size());
  double west[G] = {};
  for (std::size_t e = 0; e < common; ++e) {
#pragma GCC unroll 4
    for (int g = 0; g < G; ++g) {
      const std::size_t i = row[2 * g] + e;
      const std::int32_t* k = nb + 6 * i;
      const double wx = k[0] == none ? 0.0 : west[g];
      west[g] = w[i] = (r[i] + precon[k[0]] * wx + precon[k[2]] * w[k[2]] + precon[k[4]] * w[k[4]]) * precon[i];
    }
  }
  for (int g = 0; g < G; ++g)
    for (std::size_t i = row[2 * g] + common; i < row[2 * g + 1]; ++i) forward_one(nb, precon, r, w, i);
}

// The same group backwards: the tails first, then the common part, each row
// from its end, carrying the +x neighbour's result (`east`). A row without a
// tail starts from 0: its last unknown has no +x coupling (the unknown after
// it is another row's, which another part may be writing).
template <int G>
[[gnu::always_inline]] inline void backward_rows(PoissonWorkspace& ws, const std::uint32_t* row) {
  const std::int32_t* nb = ws.neighbours.data();
  const double* precon = ws.precon.data();
  const double* q = ws.w.data();
  double* z = ws.z.data();
  const std::size_t common = common_length<G>(row);
  for (int g = 0; g < G; ++g)
    for (std::size_t i = row[2 * g + 1]; i-- > row[2 * g] + common;) backward_one(nb, precon, q, z, i);
  const std::int32_t none = std::int32_t(ws.cells.size());
  double east[G];
  for (int g = 0; g < G; ++g) east[g] = common < row[2 * g + 1] - row[2 * g] ? z[row[2 * g] + common] : 0.0;
  for (std::size_t e = common; e-- > 0;) {
#pragma GCC unroll 4
    for (int g = 0; g < G; ++g) {
      const std::size_t i = row[2 * g] + e;
      const std::int32_t* k = nb + 6 * i;
      const double zx = k[1] == none ? 0.0 : east[g];
      east[g] = z[i] = (q[i] + precon[i] * (zx + z[k[3]] + z[k[5]])) * precon[i];
    }
  }
}

// forward_rows / backward_rows for a group of `count` <= kSweepLanes rows.
template <bool Update>
[[gnu::always_inline]] inline void forward_group(PoissonWorkspace& ws, const std::uint32_t* row, std::uint32_t count,
                                                 CgUpdate u) {
  for_group_size<kSweepLanes>(count, [&](auto size) __attribute__((always_inline)) {
    forward_rows<decltype(size)::value, Update>(ws, row, u);
  });
}

[[gnu::always_inline]] inline void backward_group(PoissonWorkspace& ws, const std::uint32_t* row, std::uint32_t count) {
  for_group_size<kSweepLanes>(count, [&](auto size) __attribute__((always_inline)) {
    backward_rows<decltype(size)::value>(ws, row);
  });
}

// Compact index of the first unknown at or after box row `j` of plane `k`.
std::uint32_t row_start(const PoissonWorkspace& ws, int k, int j) {
  const std::size_t row = std::size_t(ws.dims.nx), plane = row * std::size_t(ws.dims.ny);
  const std::uint32_t first = std::uint32_t(plane * std::size_t(k) + row * std::size_t(j));
  return std::uint32_t(std::lower_bound(ws.cells.begin(), ws.cells.end(), first) - ws.cells.begin());
}

// ws.row_unknowns: the unknowns per y row, summed over the planes.
void count_rows(PoissonWorkspace& ws) {
  const std::size_t nx = std::size_t(ws.dims.nx), ny = std::size_t(ws.dims.ny);
  ws.row_unknowns.assign(ny, 0);
  for (const std::uint32_t c : ws.cells) ++ws.row_unknowns[(c / nx) % ny];
}

// The sweep schedule of `parts` parts, each a band of y rows
// [part_rows[t], part_rows[t + 1]): the planes in blocks of kSweepLanes, and
// in each block a wavefront skewed by one row per plane, whose step `step`
// sweeps band row step - b of plane k0 + b for every plane b of the block (a
// band of h rows has h + lanes - 1 steps, some maybe without unknowns). Row
// (j, k) needs rows (j - 1, k) and (j, k - 1) forward ((j + 1, k) and
// (j, k + 1) backward, the schedule reversed): the first is one step earlier
// or, for the band's first row, in the band below (precondition_part waits
// for it), the second one step earlier in the same block or in the block
// before, so the rows of a step are independent. A block keeps its planes'
// data streaming in order. Part t's groups start at sweep_part_groups[t],
// block B's h + kSweepLanes - 1 groups after block B - 1's. Capacity for the
// whole box on first use, so later solves do not allocate.
void plan_schedule(PoissonWorkspace& ws, int parts) {
  const int ny = ws.dims.ny, nz = ws.dims.nz;
  const std::size_t nx = std::size_t(ws.dims.nx), blocks = std::size_t(nz + kSweepLanes - 1) / kSweepLanes;
  const std::size_t box_rows = std::size_t(ny) * std::size_t(nz);
  // Any team (parts <= ny): at most blocks * (ny + parts * (kSweepLanes - 1)) groups.
  const std::size_t most_groups = blocks * std::size_t(ny) * kSweepLanes + 1;
  if (ws.sweep_rows.capacity() < 2 * box_rows) ws.sweep_rows.reserve(2 * box_rows);
  if (ws.sweep_groups.capacity() < most_groups) ws.sweep_groups.reserve(most_groups);
  if (ws.sweep_part_groups.capacity() < std::size_t(ny) + 1) ws.sweep_part_groups.reserve(std::size_t(ny) + 1);
  ws.sweep_rows.clear();
  ws.sweep_groups.clear();
  ws.sweep_part_groups.resize(std::size_t(parts) + 1);
  const std::uint32_t* cells = ws.cells.data();
  const std::size_t m = ws.cells.size();
  for (int t = 0; t < parts; ++t) {
    ws.sweep_part_groups[std::size_t(t)] = std::uint32_t(ws.sweep_groups.size());
    const int j0 = ws.part_rows[std::size_t(t)], h = ws.part_rows[std::size_t(t) + 1] - j0;
    for (int k0 = 0; k0 < nz; k0 += kSweepLanes) {
      const int lanes = std::min(kSweepLanes, nz - k0);
      // at[b]: the first unknown of plane k0 + b's next band row; each plane's
      // rows come in order, so one pass over the band's unknowns finds them all.
      std::uint32_t at[kSweepLanes];
      for (int b = 0; b < lanes; ++b) at[b] = row_start(ws, k0 + b, j0);
      for (int step = 0; step < h + lanes - 1; ++step) {
        ws.sweep_groups.push_back(std::uint32_t(ws.sweep_rows.size() / 2));
        for (int b = std::max(0, step - h + 1); b < std::min(lanes, step + 1); ++b) {
          const std::size_t next_row = (std::size_t(k0 + b) * std::size_t(ny) + std::size_t(j0 + step - b + 1)) * nx;
          const std::uint32_t begin = at[b];
          while (at[b] < m && cells[at[b]] < next_row) ++at[b];
          if (at[b] == begin) continue;
          ws.sweep_rows.push_back(begin);
          ws.sweep_rows.push_back(at[b]);
        }
      }
    }
  }
  ws.sweep_part_groups[std::size_t(parts)] = std::uint32_t(ws.sweep_groups.size());
  ws.sweep_groups.push_back(std::uint32_t(ws.sweep_rows.size() / 2));
}

// Spins (then yields: the machine may be shared) until `counter` reaches `target`.
void wait_for(const std::atomic<long>& counter, long target) {
  for (int spins = 0; counter.load(std::memory_order_acquire) < target; ++spins)
    if (spins > 64) std::this_thread::yield();
}

}  // namespace

namespace {

// One unknown of the factor, 1 / sqrt(e) with modification tau, from its
// coupled -x, -y, -z neighbours' factors. `cut_below`: i's -y coupling counts
// as absent; `cut_above`: so do the +y couplings of i's row (the split_row of
// build_incomplete_cholesky).
[[gnu::always_inline]] inline void factor_one(const std::int32_t* __restrict nb, const double* __restrict diagonal,
                                              double* precon, std::int32_t none, double tau, std::size_t i,
                                              bool cut_below = false, bool cut_above = false) {
  double e = diagonal[i];
  for (int a = 0; a < 3; ++a) {
    const std::int32_t n = nb[6 * i + 2 * a];
    if (n == none || (a == 1 && cut_below)) continue;
    const double pn2 = precon[n] * precon[n];
    // Couplings of n towards its upper neighbours along the other axes; n
    // (the -x or -z neighbour) is in i's row, so its +y coupling is cut
    // when i's is.
    int others = 0;
    for (int b = 0; b < 3; ++b)
      if (b != a && nb[6 * std::size_t(n) + 2 * b + 1] != none && !(b == 1 && cut_above)) ++others;
    e -= pn2 * (1.0 + tau * others);
  }
  if (e < kMicSafety * diagonal[i]) e = diagonal[i];
  precon[i] = 1.0 / std::sqrt(e);
}

}  // namespace

void build_incomplete_cholesky(PoissonWorkspace& ws, double tau, int split_row) {
  const std::size_t count = ws.cells.size();
  const std::size_t nx = std::size_t(ws.dims.nx), ny = std::size_t(ws.dims.ny);
  const std::int32_t none = std::int32_t(count);
  for (std::size_t i = 0; i < count; ++i) {
    const int row = split_row >= 0 ? int((ws.cells[i] / nx) % ny) : -1;
    factor_one(ws.neighbours.data(), ws.diagonal.data(), ws.precon.data(), none, tau, i,
               split_row >= 0 && row == split_row, split_row >= 0 && row == split_row - 1);
  }
}

namespace {

// f on every unknown of a group of G rows, interleaved as forward_rows does.
template <int G, class F>
[[gnu::always_inline]] inline void interleave_rows(const std::uint32_t* row, F&& f) {
  const std::size_t common = common_length<G>(row);
  for (std::size_t e = 0; e < common; ++e) {
#pragma GCC unroll 4
    for (int g = 0; g < G; ++g) f(row[2 * g] + e);
  }
  for (int g = 0; g < G; ++g)
    for (std::size_t i = row[2 * g] + common; i < row[2 * g + 1]; ++i) f(i);
}

// The least j + 1 such that the unknowns of the y rows 0..j (ws.row_unknowns,
// from count_rows) reach the fraction part / parts of all unknowns; ny if
// no j does.
int quantile_rows(const PoissonWorkspace& ws, int part, int parts) {
  const double target = double(ws.cells.size()) * part / parts;
  double running = 0.0;
  for (int j = 0; j < ws.dims.ny; ++j) {
    running += ws.row_unknowns[std::size_t(j)];
    if (running >= target) return j + 1;
  }
  return ws.dims.ny;
}

// Splits the box's y rows into `parts` bands of about equal unknown counts
// (cut at quantile_rows), each at least one row (parts <= ny: solve_pcg).
void split_bands(PoissonWorkspace& ws, int parts) {
  const int ny = ws.dims.ny;
  ws.part_rows.assign(std::size_t(parts) + 1, ny);
  ws.part_rows[0] = 0;
  if (parts > 1) count_rows(ws);
  for (int t = 1; t < parts; ++t)
    ws.part_rows[std::size_t(t)] =
        std::min(std::max(quantile_rows(ws, t, parts), ws.part_rows[std::size_t(t) - 1] + 1), ny - (parts - t));
}

}  // namespace

void plan_sweeps(PoissonWorkspace& ws, int parts) {
  split_bands(ws, parts);
  plan_schedule(ws, parts);
  // The counters only ever grow (progress_parts: the parts they have room
  // for), so a solve whose team differs from the last one's (the tuner
  // switches between one thread and all) does not allocate; this team uses
  // the first 2 * parts.
  if (ws.progress_parts < parts) {
    ws.progress.reset(new PoissonWorkspace::Progress[std::size_t(2 * parts)]);
    ws.progress_parts = parts;
  }
  for (int t = 0; t < 2 * parts; ++t) ws.progress[std::size_t(t)].steps.store(0, std::memory_order_relaxed);
}

// Part `t` of the `sweep`-th preconditioner application (counted from 0):
// its band's groups, block by block (plan_schedule), handing over to the
// neighbouring bands through the progress counters as SweepHandover says.
FLIPBENCH_KERNEL void precondition_part(PoissonWorkspace& ws, int t, int parts, long sweep,
                                        const CgUpdate* update) {
  const int nz = ws.dims.nz;
  const SweepHandover handover(ws.dims);
  const int* band = ws.part_rows.data() + t;
  const int h = band[1] - band[0];
  const int h_below = t > 0 ? band[0] - band[-1] : 0, h_above = t + 1 < parts ? band[2] - band[1] : 0;
  const std::uint32_t* group = ws.sweep_groups.data() + ws.sweep_part_groups[std::size_t(t)];
  const std::uint32_t* rows = ws.sweep_rows.data();
  std::atomic<long>& forward = ws.progress[std::size_t(t)].steps;
  std::atomic<long>& backward = ws.progress[std::size_t(parts + t)].steps;
  // One part: the update as one pass over all unknowns (w is A z everywhere
  // until the sweep starts); more: each row's just before it is swept.
  const bool per_row = update && parts > 1;
  if (update && parts == 1) apply_cg_update(ws, *update, 0, ws.cells.size());
  const CgUpdate u = update ? *update : CgUpdate{};
  for (long block = 0; block < handover.blocks; ++block) {
    const int lanes = std::min<int>(kSweepLanes, nz - int(block) * kSweepLanes);
    const std::uint32_t* g = group + block * (h + kSweepLanes - 1);
    for (int step = 0; step < h + lanes - 1; ++step) {
      const long target = handover.forward_wait(sweep, block, step, lanes, h_below);
      if (target > 0) wait_for(ws.progress[std::size_t(t - 1)].steps, target);
      const std::uint32_t* row = rows + 2 * std::size_t(g[step]);
      if (per_row) forward_group<true>(ws, row, g[step + 1] - g[step], u);
      else forward_group<false>(ws, row, g[step + 1] - g[step], u);
      if (parts > 1) forward.store(handover.forward_count(sweep, block, step), std::memory_order_release);
    }
  }
  for (long back = 0; back < handover.blocks; ++back) {
    const long block = handover.blocks - 1 - back;
    const int lanes = std::min<int>(kSweepLanes, nz - int(block) * kSweepLanes);
    const std::uint32_t* g = group + block * (h + kSweepLanes - 1);
    const int steps = h + lanes - 1;
    for (int step = steps; step-- > 0;) {
      const long target = handover.backward_wait(sweep, back, step, h, lanes, h_above);
      if (target > 0) wait_for(ws.progress[std::size_t(parts + t + 1)].steps, target);
      backward_group(ws, rows + 2 * std::size_t(g[step]), g[step + 1] - g[step]);
      if (parts > 1) backward.store(handover.backward_count(sweep, back, steps, step), std::memory_order_release);
    }
  }
}

// The groups in storage order (part by part, each block by block) are a
// forward order too: a part's rows read only its own earlier rows and the
// bands below.
void build_incomplete_cholesky_interleaved(PoissonWorkspace& ws, double tau) {
  const std::int32_t* nb = ws.neighbours.data();
  const double* diagonal = ws.diagonal.data();
  double* precon = ws.precon.data();
  const std::int32_t none = std::int32_t(ws.cells.size());
  const std::uint32_t* group = ws.sweep_groups.data();
  const std::uint32_t* rows = ws.sweep_rows.data();
  for (std::size_t g = 0; g + 1 < ws.sweep_groups.size(); ++g) {
    const std::uint32_t* row = rows + 2 * std::size_t(group[g]);
    const auto factor = [&](std::size_t i) { factor_one(nb, diagonal, precon, none, tau, i); };
    for_group_size<kSweepLanes>(group[g + 1] - group[g], [&](auto size) __attribute__((always_inline)) {
      interleave_rows<decltype(size)::value>(row, factor);
    });
  }
}

int plan_blocks(PoissonWorkspace& ws) {
  const Dims& d = ws.dims;
  count_rows(ws);
  const int split = quantile_rows(ws, 1, 2);
  // Per plane: its first unknown, then the first of rows split - 1, split and
  // split + 1 (clamped to the plane); the next plane's first closes the list.
  ws.block_bounds.resize(4 * std::size_t(d.nz) + 1);
  for (int k = 0; k < d.nz; ++k) {
    std::uint32_t* b = ws.block_bounds.data() + 4 * std::size_t(k);
    b[0] = row_start(ws, k, 0);
    b[1] = row_start(ws, k, std::max(split - 1, 0));
    b[2] = row_start(ws, k, split);
    b[3] = row_start(ws, k, std::min(split + 1, d.ny));
  }
  ws.block_bounds.back() = std::uint32_t(ws.cells.size());
  return split;
}

namespace {

// Band 0 is rows [0, split) of every plane, band 1 rows [split, ny); each
// sweeps its planes in order, with the coupling across the boundary cut.
[[gnu::always_inline]] inline void sweep_band(PoissonWorkspace& ws, int band, const CgUpdate* update) {
  const std::uint32_t* b = ws.block_bounds.data();
  const int nz = ws.dims.nz;
  if (band == 0) {
    for (int k = 0; k < nz; ++k) forward_sweep(ws, b[4 * k], b[4 * k + 2], update);
    for (int k = nz; k-- > 0;) {
      backward_sweep<true>(ws, b[4 * k + 1], b[4 * k + 2]);
      backward_sweep(ws, b[4 * k], b[4 * k + 1]);
    }
  } else {
    for (int k = 0; k < nz; ++k) {
      forward_sweep<true>(ws, b[4 * k + 2], b[4 * k + 3], update);
      forward_sweep(ws, b[4 * k + 3], b[4 * k + 4], update);
    }
    for (int k = nz; k-- > 0;) backward_sweep(ws, b[4 * k + 2], b[4 * k + 4]);
  }
}

}  // namespace

FLIPBENCH_KERNEL void precondition_blocks(PoissonWorkspace& ws, int t, int parts, const CgUpdate* update) {
  if (parts == 1) {
    sweep_band(ws, 0, update);
    sweep_band(ws, 1, update);
  } else if (t < 2) {
    sweep_band(ws, t, update);
  }
}

}  // namespace flipcore
