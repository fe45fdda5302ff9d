#include "poisson.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "dispatch.hpp"
#include "mic0.hpp"
#include "multigrid.hpp"
#include "parallel.hpp"
#include "spin_barrier.hpp"

namespace flipcore {
namespace {

// Below this many unknowns the solve runs on one thread: a CG iteration has
// two barriers and two pipelined sweeps, which cost more than they share out
// on a system of a few thousand unknowns.
constexpr std::size_t kParallelUnknowns = 4096;

// Row n of A x: the diagonal term less the six couplings, in pairs per axis
// (the one order every product of A in this file uses).
[[gnu::always_inline]] inline double row_product(const double* diagonal, const std::int32_t* nb, const double* x,
                                                 std::size_t n) {
  const std::int32_t* k = nb + 6 * n;
  return diagonal[n] * x[n] - ((x[k[0]] + x[k[1]]) + (x[k[2]] + x[k[3]]) + (x[k[4]] + x[k[5]]));
}

// Block-wise dot products with the blocks of deterministic_sum (parallel.hpp):
// thread t of `parts` fills its share of the block partials; after a barrier,
// sum_blocks adds them in block order on every thread.
std::size_t block_count(std::size_t m) { return (m + kReductionBlock - 1) / kReductionBlock; }

double sum_blocks(const std::vector<double>& partial, std::size_t m) {
  double total = 0.0;
  for (std::size_t b = 0; b < block_count(m); ++b) total += partial[b];
  return total;
}

// This thread's share [begin, end) of the unknowns for the element-wise steps:
// the blocks whose dot partials it computes, so a step and its dot need no
// barrier between them.
struct Range {
  std::size_t begin, end;
};
Range share(std::size_t m, int t, int parts) {
  const std::size_t blocks = block_count(m);
  return {std::min(m, blocks * t / parts * kReductionBlock), std::min(m, blocks * (t + 1) / parts * kReductionBlock)};
}

}  // namespace

template <typename T>
std::size_t capacity_bytes(const std::vector<T>& v) {
  return v.capacity() * sizeof(T);
}

std::size_t memory_bytes(const PoissonWorkspace& ws) {
  std::size_t total = capacity_bytes(ws.open) + capacity_bytes(ws.unknown) + capacity_bytes(ws.cells) +
                      capacity_bytes(ws.compact) + capacity_bytes(ws.row_first) + capacity_bytes(ws.neighbours) +
                      capacity_bytes(ws.part_rows) +
                      capacity_bytes(ws.row_unknowns) + capacity_bytes(ws.block_bounds) +
                      capacity_bytes(ws.sweep_rows) + capacity_bytes(ws.sweep_groups) +
                      capacity_bytes(ws.sweep_part_groups) +
                      std::size_t(2 * ws.progress_parts) * sizeof(PoissonWorkspace::Progress);
  for (const std::vector<double>* v : {&ws.x, &ws.b, &ws.diagonal, &ws.precon, &ws.xc, &ws.bc, &ws.r, &ws.z, &ws.s,
                                       &ws.q, &ws.w, &ws.partial[0], &ws.partial[1], &ws.partial[2]})
    total += capacity_bytes(*v);
  if (ws.multigrid)
    for (const MultigridLevel& l : ws.multigrid->levels) {
      total += capacity_bytes(l.type) + capacity_bytes(l.compact) + capacity_bytes(l.cells) +
               capacity_bytes(l.neighbours) + capacity_bytes(l.colour[0]) + capacity_bytes(l.colour[1]) +
               capacity_bytes(l.parent);
      for (const std::vector<double>* v : {&l.diagonal, &l.x, &l.b, &l.residual}) total += capacity_bytes(*v);
    }
  return total;
}

PoissonWorkspace::PoissonWorkspace() = default;
PoissonWorkspace::~PoissonWorkspace() = default;

void PoissonWorkspace::reset(const Dims& d, double diagonal_shift) {
  dims = d;
  shift = diagonal_shift;
  const std::size_t n = d.size();
  open.assign(n, 0);
  unknown.assign(n, 0);
  // b is read only where `unknown` is set: sized, not cleared. x is 0 off
  // `cells` (solve_pcg writes it only there), so clearing those entries
  // clears it whole, whatever box it held before.
  b.resize(n);
  for (const std::uint32_t c : cells) x[c] = 0.0;
  x.resize(n);
  cells.clear();
  // Room for every box cell as an unknown, so that no later step allocates
  // when its fluid region grows (tests/allocation_test.cpp).
  if (cells.capacity() < n) {
    cells.reserve(n);
    row_first.reserve(std::size_t(d.ny) * std::size_t(d.nz) + 1);
    neighbours.reserve(6 * n);
    for (std::vector<double>* v : {&diagonal, &precon, &xc, &bc, &r, &z, &s, &q, &w}) v->reserve(n + 1);
    for (std::vector<double>& p : partial) p.reserve(n / kReductionBlock + 1);
  }
}

namespace {

// A closed system is solvable only if its right-hand side sums to zero. The
// pressure's does (zero flux through solid faces); the density solve's
// clamped error (docs/method.md stage 2) does not, and without this the pinned cell would absorb
// the whole excess and become a sink. Subtracting the mean over the set makes
// over-dense cells push and the rest absorb; then the unknown with the lowest
// index is fixed at 0 and its equation dropped (it holds anyway). False when
// there is no unknown to pin.
bool pin_closed_system(PoissonWorkspace& ws) {
  const std::size_t m = ws.cells.size();
  if (m == 0) return false;
  double sum = 0.0;
  for (std::size_t n = 0; n < m; ++n) sum += ws.b[ws.cells[n]];  // in ascending box index
  const double mean = sum / double(m);
  for (std::size_t n = 0; n < m; ++n) ws.b[ws.cells[n]] -= mean;
  ws.unknown[ws.cells[0]] = 0;  // now a Dirichlet neighbour of the rest
  return true;
}

// The unknowns per box row (row_first), then the compact unknown list and the
// box -> compact map (m off the unknowns) in one pass, each row from its first
// unknown: both passes shared out by z planes on a large box.
void index_unknowns(PoissonWorkspace& ws, int threads) {
  const Dims d = ws.dims;
  const std::size_t nx = std::size_t(d.nx), ny = std::size_t(d.ny), rows = ny * std::size_t(d.nz);
  const std::uint8_t* unknown = ws.unknown.data();
  ws.row_first.resize(rows + 1);
  std::uint32_t* first = ws.row_first.data();
  first[0] = 0;
  parallel_planes(d.nz, nx * ny, threads, [&](int k) {
    for (std::size_t r = std::size_t(k) * ny; r < std::size_t(k + 1) * ny; ++r) {
      std::uint32_t count = 0;
      for (std::size_t i = r * nx; i < (r + 1) * nx; ++i) count += unknown[i];
      first[r + 1] = count;
    }
  });
  for (std::size_t r = 0; r < rows; ++r) first[r + 1] += first[r];
  const std::int32_t m = std::int32_t(first[rows]);
  ws.cells.resize(first[rows]);
  ws.compact.resize(ws.unknown.size());
  std::uint32_t* cells = ws.cells.data();
  std::int32_t* compact = ws.compact.data();
  parallel_planes(d.nz, nx * ny, threads, [&](int k) {
    for (std::size_t r = std::size_t(k) * ny; r < std::size_t(k + 1) * ny; ++r) {
      std::int32_t n = std::int32_t(first[r]);
      for (std::size_t i = r * nx; i < (r + 1) * nx; ++i) {
        compact[i] = unknown[i] ? n : m;
        if (unknown[i]) cells[n++] = std::uint32_t(i);
      }
    }
  });
}

// Sizes a compact vector to m + 1 with the zero sentinel at m. The other
// entries keep what they held: a solve writes each before it reads it (the
// factor, load_guess or the zero start, the CG's first pass, the sweeps,
// w = A z). Debug builds fill them with NaN, so that a read before the write
// shows in the tests.
void size_with_sentinel(std::vector<double>& v, std::size_t m) {
  v.resize(m + 1);
#ifndef NDEBUG
  std::fill(v.begin(), v.begin() + std::ptrdiff_t(m), std::numeric_limits<double>::quiet_NaN());
#endif
  v[m] = 0.0;
}

// The couplings, diagonal and compact right-hand side of every unknown; true
// when no unknown has an open neighbour off the unknowns (docs/method.md,
// "Closed, completely filled containers": a pure-Neumann system is singular).
bool couple_unknowns(PoissonWorkspace& ws, int threads) {
  const std::ptrdiff_t st[3] = {ws.dims.stride(0), ws.dims.stride(1), ws.dims.stride(2)};
  const std::size_t m = ws.cells.size();
  ws.neighbours.resize(6 * m);
  ws.diagonal.resize(m);
  ws.bc.resize(m + 1);
  ws.bc[m] = 0.0;
  std::atomic<bool> leaks{false};
  const std::uint8_t* open = ws.open.data();
  const std::int32_t* compact = ws.compact.data();
  std::int32_t* neighbours = ws.neighbours.data();
  parallel_for(m, threads, [&](std::size_t n) {
    const std::size_t i = ws.cells[n];
    int count = 0;
    bool outside = false;
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up) {
        std::int32_t coupled = std::int32_t(m);
        if (open[i] & neighbour_bit(a, up)) {
          ++count;
          coupled = compact[up ? i + st[a] : i - st[a]];  // m if not an unknown
          outside |= std::size_t(coupled) == m;
        }
        neighbours[6 * n + 2 * a + up] = coupled;
      }
    ws.diagonal[n] = ws.shift + count;
    ws.bc[n] = ws.b[i];
    if (outside && !leaks.load(std::memory_order_relaxed)) leaks.store(true, std::memory_order_relaxed);
  });
  return !leaks.load();
}

}  // namespace

void PoissonWorkspace::finalize(int threads) {
  index_unknowns(*this, threads);
  // A positive shift (viscosity) is never singular; a closed system is
  // indexed again once its first unknown is pinned.
  if (couple_unknowns(*this, threads) && shift == 0.0 && pin_closed_system(*this)) {
    index_unknowns(*this, threads);
    couple_unknowns(*this, threads);
  }
  const std::size_t m = cells.size();
  for (std::vector<double>* v : {&precon, &xc, &r, &z, &s, &q, &w}) size_with_sentinel(*v, m);
}

namespace {

// The preconditioned CG of Chronopoulos and Gear (1989) on thread t of
// `parts` (inside the parallel region): the same iterates as textbook CG in
// exact arithmetic, but the three dot products of an iteration, r.z, (Az).z
// and r.r, are taken in one pass after z = M^-1 r, and the direction update
// s = z + beta s, q = A s = w + beta q, x += alpha s, r -= alpha q runs inside
// the preconditioner's forward sweep (mic0.cpp), so an iteration has two
// barriers instead of five. Every thread computes the same scalars from the
// same block sums, so all take the same branches. The convergence test is the
// textbook one, ||r|| <= target on the recursively updated residual (the
// final residual is recomputed from x by solve_pcg).
// `warm`: x and q hold the guess g and A g, and the start is scale * g
// (load_guess); else x = 0.
FLIPBENCH_KERNEL int cg_iterations(PoissonWorkspace& ws, const SolveSettings& settings, double target, bool warm,
                                   double scale, int t, int parts, SpinBarrier& barrier) {
  const std::size_t m = ws.cells.size();
  const bool multigrid = settings.multigrid;
  const bool precondition = !multigrid && settings.preconditioner != Preconditioner::none;
  const bool banded = !multigrid && settings.preconditioner == Preconditioner::mic0_blocks;
  const Range own = share(m, t, parts);
  const std::int32_t* nb = ws.neighbours.data();
  double *r = ws.r.data(), *z = ws.z.data(), *s = ws.s.data(), *q = ws.q.data(), *w = ws.w.data();
  const double* diagonal = ws.diagonal.data();
  long sweep = 0;
  // z = M^-1 r, after `update` (nullptr: none) on every unknown.
  auto apply_preconditioner = [&](const CgUpdate* update) {
    if (multigrid) {
      if (update) apply_cg_update(ws, *update, own.begin, own.end);
      barrier.wait();
      ws.multigrid->apply(ws, t, barrier);
    } else if (banded) {
      precondition_blocks(ws, t, parts, update);
    } else if (precondition) {
      precondition_part(ws, t, parts, sweep++, update);
    } else {
      if (update) apply_cg_update(ws, *update, own.begin, own.end);
      std::copy(r + own.begin, r + own.end, z + own.begin);
    }
  };
  // w = A z and the block partials of r.z, w.z, r.r, in one pass over this
  // thread's blocks (each block summed in index order, as deterministic_sum).
  const std::size_t blocks = block_count(m);
  auto multiply_and_dots = [&] {
    for (std::size_t b = blocks * t / parts; b < blocks * (t + 1) / parts; ++b) {
      const std::size_t end = std::min(m, (b + 1) * kReductionBlock);
      double rz = 0.0, wz = 0.0, rr = 0.0;
      for (std::size_t n = b * kReductionBlock; n < end; ++n) {
        const double wn = row_product(diagonal, nb, z, n);
        w[n] = wn;
        rz += r[n] * z[n];
        wz += wn * z[n];
        rr += r[n] * r[n];
      }
      ws.partial[0][b] = rz;
      ws.partial[1][b] = wz;
      ws.partial[2][b] = rr;
    }
  };
  double* x = ws.xc.data();
  const double* bc = ws.bc.data();
  for (std::size_t i = own.begin; i < own.end; ++i) {
    if (warm) {
      x[i] *= scale;
      r[i] = bc[i] - q[i] * scale;
    } else {
      x[i] = 0.0;
      r[i] = bc[i];
    }
    s[i] = 0.0;
    q[i] = 0.0;
  }
  barrier.wait();
  apply_preconditioner(nullptr);
  barrier.wait();
  multiply_and_dots();
  barrier.wait();
  double rz = sum_blocks(ws.partial[0], m);
  if (std::sqrt(sum_blocks(ws.partial[2], m)) <= target) return 0;
  double sq = sum_blocks(ws.partial[1], m);  // s.As with s = z
  CgUpdate step;
  int iterations = 0;
  for (int it = 1; it <= settings.max_iterations; ++it) {
    if (!(sq > 0.0)) break;  // breakdown: the direction carries no energy
    step.alpha = rz / sq;
    // Each thread has read the partials before any writes the next ones: the
    // barrier after the sweeps separates them.
    apply_preconditioner(&step);
    barrier.wait();
    multiply_and_dots();
    barrier.wait();
    iterations = it;
    if (std::sqrt(sum_blocks(ws.partial[2], m)) <= target) break;
    const double rz_new = sum_blocks(ws.partial[0], m);
    step.beta = rz_new / rz;
    // s_new.A s_new = z.Az - beta^2 s.As, with beta s.As = rz_new / alpha.
    sq = sum_blocks(ws.partial[1], m) - step.beta * rz_new / step.alpha;
    rz = rz_new;
  }
  return iterations;
}

constexpr long kProbeEvery = 16;

// Whether this solve runs on all threads (see PoissonWorkspace::Tuning).
bool choose_parallel(PoissonWorkspace::Tuning& tuning) {
  const long n = tuning.solves++;
  if (tuning.cost_ns[1] == 0.0) return true;
  if (tuning.cost_ns[0] == 0.0) return false;
  const bool faster = tuning.cost_ns[1] < tuning.cost_ns[0];
  return n % kProbeEvery == 0 ? !faster : faster;
}

void record_cost(PoissonWorkspace::Tuning& tuning, bool parallel, double ns, int iterations, std::size_t m) {
  if (iterations < 1) return;
  const double cost = ns / (double(iterations) * double(m));
  double& average = tuning.cost_ns[parallel];
  average = average == 0.0 ? cost : 0.7 * average + 0.3 * cost;
}

// Whether a multiple alpha * guess (in `alpha`) starts the solve: the one
// nearest the solution in the A-norm, alpha = (g.b) / (g.A g), whose error ||x - x*||_A is then below the zero start's whenever
// g.b != 0 (the energy 1/2 x.Ax - x.b falls by (g.b)^2 / (2 g.A g)); false
// when the guess carries nothing. Leaves g in xc and A g in q, for cg_iterations
// to scale. Its residual may still be about ||b|| (0.4-1.2 ||b|| on
// dense_blob and the 3D dam break): the iterations it saves come from the
// error it removes, not from a smaller first residual. The two dots are
// summed per reduction block in index order, then over the blocks in order
// (deterministic_sum's order), in the pass that computes A g.
bool load_guess(PoissonWorkspace& ws, const float* guess, int threads, double& alpha) {
  const std::size_t m = ws.cells.size();
  double* g = ws.xc.data();
  const std::uint32_t* cells = ws.cells.data();
  parallel_for(m, threads, [&](std::size_t n) { g[n] = double(guess[cells[n]]); });
  const std::int32_t* nb = ws.neighbours.data();
  const double *diagonal = ws.diagonal.data(), *bc = ws.bc.data();
  double* q = ws.q.data();
  parallel_for(block_count(m), threads, [&](std::size_t b) {
    const std::size_t end = std::min(m, (b + 1) * kReductionBlock);
    double gb = 0.0, gag = 0.0;
    for (std::size_t n = b * kReductionBlock; n < end; ++n) {
      q[n] = row_product(diagonal, nb, g, n);
      gb += g[n] * bc[n];
      gag += g[n] * q[n];
    }
    ws.partial[0][b] = gb;
    ws.partial[1][b] = gag;
  }, kMinParallelItems / kReductionBlock);
  const double gb = sum_blocks(ws.partial[0], m), gag = sum_blocks(ws.partial[1], m);
  if (!(gag > 0.0) || gb == 0.0) return false;
  alpha = gb / gag;
  return true;
}

}  // namespace

SolveResult solve_pcg(PoissonWorkspace& ws, SolveKind kind, const SolveSettings& settings, int threads,
                      const float* guess) {
  SolveResult result;
  const std::size_t m = ws.cells.size();
  PoissonWorkspace::Tuning& tuning = ws.tuning[int(kind)];
  const int caller_threads = threads;  // for the passes outside the CG
  if (m < kParallelUnknowns) threads = 1;
  const bool parallel = threads > 1 && choose_parallel(tuning);
  if (!parallel) threads = 1;
  const auto start = std::chrono::steady_clock::now();
  // The pipeline needs as many y rows as parts; a thread the OS withholds
  // would stall it, so the region is entered with exactly `threads` threads.
  threads = std::max(1, std::min(threads, ws.dims.ny));
  const double b_norm = std::sqrt(deterministic_sum(m, 1, [&](std::size_t i) { return ws.bc[i] * ws.bc[i]; }));
  if (m == 0 || b_norm == 0.0) {
    for (const std::uint32_t c : ws.cells) ws.x[c] = 0.0;  // 0 elsewhere already
    return result;
  }
  for (std::vector<double>& p : ws.partial) p.resize(std::max(p.size(), block_count(m)));
  double scale = 0.0;
  result.warm = guess && load_guess(ws, guess, caller_threads, scale);
  if (settings.multigrid) {
    if (!ws.multigrid) ws.multigrid = std::make_unique<Multigrid>();
    ws.multigrid->build(ws);
  } else if (settings.preconditioner == Preconditioner::mic0_blocks) {
    build_incomplete_cholesky(ws, kMicTau, plan_blocks(ws));
  }
  // mic0 / ic0 sweep the interleaved schedule (mic0.cpp): planned for the team
  // that runs, then factored in its order. Multigrid, none and mic0_blocks
  // never read it.
  const bool sweeps = !settings.multigrid && (settings.preconditioner == Preconditioner::mic0 ||
                                              settings.preconditioner == Preconditioner::ic0);
  const double tau = settings.preconditioner == Preconditioner::mic0 ? kMicTau : 0.0;
  const double target = settings.tolerance * b_norm;
  SpinBarrier barrier;
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    int parts = 1, t = 0;
#ifdef _OPENMP
    parts = omp_get_num_threads();  // may be fewer than asked for (nested region, thread limit)
    t = omp_get_thread_num();
#endif
#pragma omp single
    {
      if (sweeps) {
        plan_sweeps(ws, parts);
        build_incomplete_cholesky_interleaved(ws, tau);
      }
      barrier.set_parts(parts);
    }
    const int iterations = cg_iterations(ws, settings, target, result.warm, scale, t, parts, barrier);
    if (t == 0) {
      result.iterations = iterations;
      result.threads = parts;
    }
  }
  // Keyed on the team that ran, which may be smaller than the one asked for.
  if (m >= kParallelUnknowns)
    record_cost(tuning, result.threads > 1, double(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                          std::chrono::steady_clock::now() - start).count()),
                result.iterations, m);
  // ||b - A x||, summed in index order: the squares in one pass with the sum
  // on one thread, or (a large system on several) first into w, which the CG
  // no longer needs, on all threads.
  const std::int32_t* nb = ws.neighbours.data();
  const double* x = ws.xc.data();
  const auto square = [&](std::size_t n) {
    const double ax = row_product(ws.diagonal.data(), nb, x, n);
    return (ws.bc[n] - ax) * (ws.bc[n] - ax);
  };
  double r2 = 0.0;
  if (caller_threads > 1 && m >= kMinParallelItems) {
    double* squares = ws.w.data();
    parallel_for(m, caller_threads, [&](std::size_t n) { squares[n] = square(n); });
    for (std::size_t n = 0; n < m; ++n) r2 += squares[n];
  } else {
    for (std::size_t n = 0; n < m; ++n) r2 += square(n);
  }
  result.residual = std::sqrt(r2) / b_norm;
  // Back on the box, where x is 0 off the unknowns already (reset).
  for (std::size_t n = 0; n < m; ++n) ws.x[ws.cells[n]] = x[n];
  return result;
}

}  // namespace flipcore
