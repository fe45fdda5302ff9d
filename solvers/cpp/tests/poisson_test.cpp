// The CG solve itself (poisson.cpp): residual reached, one thread and two give
// the same bits, the warm start, and the per-kind thread tuning.
#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstdint>
#include <memory>
#include <vector>

#include "mic0.hpp"
#include "multigrid.hpp"
#include "poisson.hpp"
#include "spin_barrier.hpp"

namespace flipcore {
namespace {

// Solid box walls, air in a slab three cells deep at the top and in a column
// three cells wide from x = column_x (z 4 to 6), the rest unknowns; a
// pseudo-random right-hand side from `seed`.
void fill_walled_box(PoissonWorkspace& ws, const Dims& d, int threads, int column_x, std::uint32_t seed,
                     double shift) {
  ws.reset(d, shift);
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        const bool air = j >= d.ny - 3 || (i >= column_x && i < column_x + 3 && k >= 4 && k < 7);
        std::uint8_t open = 0;
        const int at[3] = {i, j, k}, n[3] = {d.nx, d.ny, d.nz};
        for (int a = 0; a < 3; ++a) {
          if (at[a] > 0) open |= neighbour_bit(a, 0);
          if (at[a] + 1 < n[a]) open |= neighbour_bit(a, 1);
        }
        seed = seed * 1664525u + 1013904223u;
        ws.open[c] = open;
        ws.unknown[c] = air ? 0 : 1;
        ws.b[c] = air ? 0.0 : double(seed >> 8) / double(1u << 24) - 0.5;
      }
  ws.finalize(threads);
}

// A 24 x 20 x 16 box (7,680 cells, above the parallel threshold of 4,096
// unknowns), the column at x = 10.
void fill_system(PoissonWorkspace& ws, int threads, double shift = 0.0) {
  fill_walled_box(ws, Dims{24, 20, 16}, threads, 10, 12345u, shift);
}

SolveSettings settings(Preconditioner p) {
  SolveSettings s;
  s.tolerance = 1e-8;
  s.max_iterations = 500;
  s.preconditioner = p;
  return s;
}

// ||b - A x|| / ||b|| on the box, recomputed independently of the solver.
double box_residual(const PoissonWorkspace& ws) {
  const Dims d = ws.dims;
  double r2 = 0.0, b2 = 0.0;
  for (std::size_t c = 0; c < ws.unknown.size(); ++c) {
    if (!ws.unknown[c]) continue;
    double ax = 0.0;
    for (int a = 0; a < 3; ++a)
      for (int up = 0; up < 2; ++up) {
        if (!(ws.open[c] & neighbour_bit(a, up))) continue;
        const std::size_t n = up ? c + d.stride(a) : c - d.stride(a);
        ax += ws.x[c] - (ws.unknown[n] ? ws.x[n] : 0.0);
      }
    r2 += (ws.b[c] - ax) * (ws.b[c] - ax);
    b2 += ws.b[c] * ws.b[c];
  }
  return std::sqrt(r2 / b2);
}

class PoissonSolve : public testing::TestWithParam<Preconditioner> {};

TEST_P(PoissonSolve, ReachesTheToleranceWithTheSameBitsOnOneAndTwoThreads) {
  PoissonWorkspace one, two;
  fill_system(one, 1);
  fill_system(two, 2);
  ASSERT_GT(one.cells.size(), 4096u);
  const SolveResult r1 = solve_pcg(one, SolveKind::pressure, settings(GetParam()), 1);
  const SolveResult r2 = solve_pcg(two, SolveKind::pressure, settings(GetParam()), 2);
  EXPECT_GT(r1.iterations, 5);
  EXPECT_LE(r1.residual, 1e-8);
  EXPECT_LE(box_residual(one), 1e-8);
  EXPECT_EQ(r1.iterations, r2.iterations);
  EXPECT_EQ(r1.residual, r2.residual);
  EXPECT_EQ(one.x, two.x);  // bit for bit
  EXPECT_EQ(r1.threads, 1);
  EXPECT_EQ(r2.threads, 2);  // the team that ran, not the one asked for
  EXPECT_GT(two.tuning[int(SolveKind::pressure)].cost_ns[1], 0.0);  // and recorded as two
}

INSTANTIATE_TEST_SUITE_P(Preconditioners, PoissonSolve,
                         testing::Values(Preconditioner::mic0, Preconditioner::ic0, Preconditioner::none,
                                         Preconditioner::mic0_blocks));

// mic0_blocks on a 10 x 8 x 6 box: the split row is where the unknowns summed
// over the planes reach half; M^-1 (every column, one thread) is symmetric,
// positive on probe vectors, and block-diagonal: nothing couples a row below
// the split with one at or above it.
TEST(Mic0Blocks, IsSymmetricPositiveDefiniteAndBlockDiagonal) {
  PoissonWorkspace ws;
  const Dims d{10, 8, 6};
  fill_walled_box(ws, d, 1, 5, 99u, 0.0);
  const int split = plan_blocks(ws);
  const std::size_t m = ws.cells.size();
  std::size_t below = 0, through = 0;
  for (int j = 0; j < d.ny; ++j) {
    if (j < split - 1) below += ws.row_unknowns[std::size_t(j)];
    if (j < split) through += ws.row_unknowns[std::size_t(j)];
  }
  EXPECT_LT(2 * below, m);
  EXPECT_GE(2 * through, m);
  build_incomplete_cholesky(ws, kMicTau, split);
  std::vector<std::vector<double>> column(m);
  for (std::size_t c = 0; c < m; ++c) {
    std::fill(ws.r.begin(), ws.r.end(), 0.0);
    ws.r[c] = 1.0;
    precondition_blocks(ws, 0, 1, nullptr);
    column[c].assign(ws.z.begin(), ws.z.begin() + std::ptrdiff_t(m));
  }
  auto row_of = [&](std::size_t n) { return int((ws.cells[n] / std::size_t(d.nx)) % std::size_t(d.ny)); };
  for (std::size_t i = 0; i < m; ++i) {
    EXPECT_GT(column[i][i], 0.0);
    for (std::size_t j = 0; j < i; ++j) {
      const bool across = (row_of(i) < split) != (row_of(j) < split);
      EXPECT_NEAR(column[i][j], column[j][i], 1e-13 * std::max(1.0, std::abs(column[i][j])));
      if (across) {
        EXPECT_EQ(column[i][j], 0.0);
      }
    }
  }
  for (std::uint32_t seed : {1u, 2u, 3u}) {
    std::vector<double> v(m), mv(m, 0.0);
    for (std::size_t i = 0; i < m; ++i) v[i] = std::sin(double(seed) * 0.77 * double(i + 1));
    for (std::size_t c = 0; c < m; ++c)
      for (std::size_t i = 0; i < m; ++i) mv[i] += column[c][i] * v[c];
    double vmv = 0.0;
    for (std::size_t i = 0; i < m; ++i) vmv += v[i] * mv[i];
    EXPECT_GT(vmv, 0.0);
  }
}

// Started from twice the solution, the A-norm scaling recovers the solution:
// no iteration is needed; from a rough guess, fewer than from zero; either
// way the same bits on one and two threads.
TEST(PoissonWarmStart, ScalesTheGuessAndMatchesAcrossThreads) {
  PoissonWorkspace ws;
  fill_system(ws, 1);
  const SolveResult cold = solve_pcg(ws, SolveKind::pressure, settings(Preconditioner::mic0), 1);
  std::vector<float> twice(ws.x.size()), rough(ws.x.size());
  for (std::size_t c = 0; c < ws.x.size(); ++c) {
    twice[c] = float(2.0 * ws.x[c]);
    rough[c] = float(ws.x[c] * (1.0 + 0.2 * std::sin(double(c))));
  }
  fill_system(ws, 1);
  const SolveResult exact = solve_pcg(ws, SolveKind::pressure, settings(Preconditioner::mic0), 1, twice.data());
  EXPECT_TRUE(exact.warm);
  EXPECT_LE(exact.iterations, 2);  // float32 rounding of the guess leaves ~1e-7
  EXPECT_LE(exact.residual, 1e-8);
  PoissonWorkspace one, two;
  fill_system(one, 1);
  fill_system(two, 2);
  const SolveResult r1 = solve_pcg(one, SolveKind::pressure, settings(Preconditioner::mic0), 1, rough.data());
  const SolveResult r2 = solve_pcg(two, SolveKind::pressure, settings(Preconditioner::mic0), 2, rough.data());
  EXPECT_LT(r1.iterations, cold.iterations);
  EXPECT_LE(r1.residual, 1e-8);
  EXPECT_EQ(r1.iterations, r2.iterations);
  EXPECT_EQ(r2.threads, 2);
  EXPECT_EQ(one.x, two.x);
}

// Each kind of solve keeps its own thread-count tuning: a density solve's
// first run measures the parallel solve for itself, whatever the pressure
// solves measured.
TEST(PoissonTuning, EachSolveKindTunesItsOwnThreadCount) {
  PoissonWorkspace ws;
  int teams[3] = {0, 0, 0};
  for (int n = 0; n < 3; ++n) {
    fill_system(ws, 2);
    teams[n] = solve_pcg(ws, SolveKind::pressure, settings(Preconditioner::mic0), 2).threads;
  }
  EXPECT_EQ(teams[0], 2);  // the first solve measures the parallel solve
  EXPECT_EQ(teams[1], 1);  // the second probes one thread
  const PoissonWorkspace::Tuning& pressure = ws.tuning[int(SolveKind::pressure)];
  const PoissonWorkspace::Tuning& density = ws.tuning[int(SolveKind::density)];
  EXPECT_EQ(pressure.solves, 3);
  EXPECT_GT(pressure.cost_ns[0], 0.0);  // the second solve probed one thread
  EXPECT_GT(pressure.cost_ns[1], 0.0);
  EXPECT_EQ(density.solves, 0);
  fill_system(ws, 2);
  EXPECT_EQ(solve_pcg(ws, SolveKind::density, settings(Preconditioner::mic0), 2).threads, 2);
  EXPECT_EQ(density.solves, 1);
  EXPECT_GT(density.cost_ns[1], 0.0);  // its first solve ran on two threads
  EXPECT_EQ(density.cost_ns[0], 0.0);
  EXPECT_EQ(ws.tuning[int(SolveKind::viscosity)].solves, 0);
}

}  // namespace
}  // namespace flipcore

namespace flipcore {
namespace {

// Any box, the column in the middle of x.
void fill_box(PoissonWorkspace& ws, const Dims& d, int threads) { fill_walled_box(ws, d, threads, d.nx / 2, 777u, 0.0); }

SolveSettings multigrid_settings() {
  SolveSettings s;
  s.tolerance = 1e-8;
  s.max_iterations = 500;
  s.multigrid = true;
  return s;
}

// M^-1 applied to v on one thread (ws.r -> ws.z).
std::vector<double> apply_multigrid(PoissonWorkspace& ws, const std::vector<double>& v) {
  std::copy(v.begin(), v.end(), ws.r.begin());
  SpinBarrier barrier;
  ws.multigrid->apply(ws, 0, barrier);
  return std::vector<double>(ws.z.begin(), ws.z.begin() + std::ptrdiff_t(v.size()));
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

// The V-cycle is a symmetric positive definite operator: u.M v = v.M u and
// v.M v > 0 (what CG needs of a preconditioner).
TEST(Multigrid, VCycleIsSymmetricPositive) {
  PoissonWorkspace ws;
  fill_box(ws, {32, 24, 20}, 1);
  ws.multigrid = std::make_unique<Multigrid>();
  ws.multigrid->build(ws);
  ASSERT_GE(ws.multigrid->used_levels, 3);
  const std::size_t m = ws.cells.size();
  std::vector<double> u(m), v(m);
  for (std::size_t i = 0; i < m; ++i) {
    u[i] = std::sin(0.37 * double(i)) + 0.1;
    v[i] = std::cos(1.3 * double(i) * double(i % 7));
  }
  const std::vector<double> mu = apply_multigrid(ws, u), mv = apply_multigrid(ws, v);
  EXPECT_NEAR(dot(u, mv), dot(v, mu), 1e-12 * std::sqrt(dot(u, mu) * dot(v, mv)));
  EXPECT_GT(dot(u, mu), 0.0);
  EXPECT_GT(dot(v, mv), 0.0);
}

// Reaches the tolerance in fewer iterations than MIC(0), with the same bits on
// one and two threads; the 64 x 48 x 44 box's first coarse level (over 8,192 unknowns)
// is smoothed by both threads, the coarser ones by one.
TEST(Multigrid, ReachesTheToleranceWithTheSameBitsOnOneAndTwoThreads) {
  for (const Dims d : {Dims{24, 20, 16}, Dims{64, 48, 44}}) {
    PoissonWorkspace mic, one, two;
    fill_box(mic, d, 1);
    fill_box(one, d, 1);
    fill_box(two, d, 2);
    const SolveResult rm = solve_pcg(mic, SolveKind::pressure, settings(Preconditioner::mic0), 1);
    const SolveResult r1 = solve_pcg(one, SolveKind::pressure, multigrid_settings(), 1);
    const SolveResult r2 = solve_pcg(two, SolveKind::pressure, multigrid_settings(), 2);
    EXPECT_LE(r1.residual, 1e-8);
    EXPECT_LE(box_residual(one), 1e-8);
    EXPECT_LT(r1.iterations, rm.iterations);
    EXPECT_EQ(r1.iterations, r2.iterations);
    EXPECT_EQ(r1.residual, r2.residual);
    EXPECT_EQ(one.x, two.x);
    EXPECT_EQ(r2.threads, 2);
    EXPECT_GT(two.tuning[int(SolveKind::pressure)].cost_ns[1], 0.0);
  }
}

// The neighbour bits of cell (i, j, k) of a closed box: every face but the box's own.
std::uint8_t inner_faces(const Dims& d, int i, int j, int k) {
  std::uint8_t open = 0;
  const int at[3] = {i, j, k}, n[3] = {d.nx, d.ny, d.nz};
  for (int a = 0; a < 3; ++a) {
    if (at[a] > 0) open |= neighbour_bit(a, 0);
    if (at[a] + 1 < n[a]) open |= neighbour_bit(a, 1);
  }
  return open;
}

// A closed, completely filled box (no air): the solve pins its first unknown,
// which becomes the only Dirichlet cell the coarse levels inherit.
TEST(Multigrid, SolvesAClosedPinnedSystem) {
  const Dims d{32, 24, 20};
  PoissonWorkspace ws;
  ws.reset(d, 0.0);
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        ws.open[c] = inner_faces(d, i, j, k);
        ws.unknown[c] = 1;
        ws.b[c] = std::sin(0.3 * i) * std::cos(0.2 * j + 0.1 * k);
      }
  ws.finalize(1);
  ASSERT_EQ(ws.cells.size() + 1, d.size());  // one cell pinned
  const SolveResult r = solve_pcg(ws, SolveKind::pressure, multigrid_settings(), 1);
  EXPECT_GT(r.iterations, 0);
  EXPECT_LE(r.residual, 1e-8);
  EXPECT_LE(box_residual(ws), 1e-8);
}

// A closed box of unknowns (pinned by finalize) with a pseudo-random
// right-hand side of nonzero sum.
void fill_closed_box(PoissonWorkspace& ws, const Dims& d, int threads, std::uint32_t seed) {
  ws.reset(d, 0.0);
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        seed = seed * 1664525u + 1013904223u;
        ws.open[c] = inner_faces(d, i, j, k);
        ws.unknown[c] = 1;
        ws.b[c] = double(seed >> 8) / double(1u << 24) - 0.25;
      }
  ws.finalize(threads);
}

// reset keeps b and the compact vectors as they were (finalize and the solve
// write each entry before reading it) and clears x only where the last solve
// wrote it: a workspace that held other systems before, larger and smaller,
// open and closed, solved cold and warm or not at all, gives a fresh
// workspace's bits (x on the whole box), and row_first counts each box row's
// unknowns.
TEST(PoissonWorkspaceReuse, GivesTheBitsOfAFreshWorkspace) {
  const Dims d{24, 20, 16};
  const Dims larger{30, 22, 18};
  std::vector<float> guess(larger.size());  // for this box and the smaller ones
  for (std::size_t c = 0; c < guess.size(); ++c) guess[c] = float(0.01 * std::sin(0.37 * double(c)));
  SolveSettings with_multigrid = settings(Preconditioner::mic0);
  with_multigrid.multigrid = true;
  for (const SolveSettings& solve : {settings(Preconditioner::mic0), settings(Preconditioner::mic0_blocks),
                                     settings(Preconditioner::none), with_multigrid})
    for (int threads : {1, 2})
      for (const float* start : {static_cast<const float*>(nullptr), static_cast<const float*>(guess.data())}) {
        PoissonWorkspace reused, fresh;
        fill_walled_box(reused, larger, threads, 4, 99u, 0.0);
        solve_pcg(reused, SolveKind::pressure, solve, threads, start ? guess.data() : nullptr);
        fill_closed_box(reused, Dims{12, 10, 8}, threads, 5u);
        solve_pcg(reused, SolveKind::density, solve, threads);
        fill_walled_box(reused, Dims{20, 22, 16}, threads, 2, 3u, 1.0);  // finalized, never solved
        fill_walled_box(reused, d, threads, 10, 12345u, 0.0);
        fill_walled_box(fresh, d, threads, 10, 12345u, 0.0);
        const SolveResult a = solve_pcg(reused, SolveKind::pressure, solve, threads, start);
        const SolveResult b = solve_pcg(fresh, SolveKind::pressure, solve, threads, start);
        ASSERT_GT(b.iterations, 0);
        EXPECT_EQ(a.iterations, b.iterations);
        EXPECT_EQ(a.warm, b.warm);
        EXPECT_EQ(a.residual, b.residual);
        EXPECT_EQ(reused.x, fresh.x);
        fill_closed_box(reused, Dims{12, 10, 8}, threads, 5u);
        fill_closed_box(fresh, Dims{12, 10, 8}, threads, 5u);
        const SolveResult c = solve_pcg(reused, SolveKind::density, solve, threads);
        const SolveResult e = solve_pcg(fresh, SolveKind::density, solve, threads);
        ASSERT_GT(e.iterations, 0);
        EXPECT_EQ(c.iterations, e.iterations);
        EXPECT_EQ(reused.x, fresh.x);
      }
  PoissonWorkspace ws;
  fill_walled_box(ws, d, 1, 10, 12345u, 0.0);
  ASSERT_EQ(ws.row_first.size(), std::size_t(d.ny * d.nz) + 1);
  for (std::size_t r = 0; r < std::size_t(d.ny * d.nz); ++r) {
    std::uint32_t count = 0;
    for (int i = 0; i < d.nx; ++i) count += ws.unknown[r * std::size_t(d.nx) + std::size_t(i)];
    EXPECT_EQ(ws.row_first[r + 1] - ws.row_first[r], count) << "row " << r;
  }
  EXPECT_EQ(ws.row_first.back(), ws.cells.size());
}

}  // namespace
}  // namespace flipcore
