// Stage 2: Implicit Density Projection (thesis eqs. 17-19, Kugelstadt et al. 2021)
// with the adaptive threshold. Solves for q = (dt^2/rho0) p2 and moves particles
// by -grad q; velocities are left alone.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include "dispatch.hpp"
#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "parallel.hpp"
#include "stencil_batch.hpp"

namespace flipcore {
namespace {

// Whether cell c reaches an AIR cell through one of its `open` neighbours.
bool touches_air(const State& s, std::size_t c, std::uint8_t open) {
  for (int a = 0; a < 3; ++a)
    for (int up = 0; up < 2; ++up) {
      if (!(open & neighbour_bit(a, up))) continue;
      const std::ptrdiff_t st = s.cells.stride(a);
      if (s.cell_type[up ? c + st : c - st] == kAir) return true;
    }
  return false;
}

// The per-cell right-hand side h^2 * clamp(rho_i/rho0 - 1, -c, c) (two_sided)
// or h^2 * min(max(0, rho_i/rho0 - 1), c) (compress_only): the density equation's
// clamp(1 - rho/rho0, -c, c) with the sign of the matrix below.
double density_error(double ratio, const DensityCorrectionSettings& dc) {
  const double excess = ratio - 1.0;
  const double lower = dc.sides == DensitySides::two_sided ? -dc.max_error : 0.0;
  return std::min(std::max(excess, lower), dc.max_error);
}

// Solve cell c's equation: sum over its non-solid (`open`) neighbours of
// (q_i - q_n) = h^2 * density_error(rho_i/rho0).
void write_equation(const State& s, PoissonWorkspace& ws, std::size_t c, std::uint8_t open) {
  ws.unknown[c] = 1;
  ws.open[c] = open;
  ws.b[c] = s.h * s.h * density_error(double(s.density[c]), s.config.density_correction);
}

// What select_solve_cells found: the solve cells (before any pinning), and
// whether one of them (before the local scope's restriction) lies above
// resample_above.
struct SolveCells {
  long count = 0;
  bool any_to_resample = false;
};

// Marks the solve cells and returns how many there are (before any pinning):
// FLUID cells, less (two_sided) the under-dense ones that touch air: such a
// cell's particles are not pulled in towards the liquid (Kugelstadt et al.),
// so a free surface is not sucked together; it acts as air (q = 0). With `ws`
// (reset, the global scope) each solve cell's equation is written in the same
// pass, which finds a cell's open neighbours once. Without it `local` keeps
// only the cells near a triggered one (local_scope.cpp), and
// assemble_density_system writes their equations. A grid loop: on one thread
// below kMinParallelItems cells, where waking a second thread costs about as
// much as the loop takes.
SolveCells select_solve_cells(State& s, PoissonWorkspace* ws) {
  std::vector<std::uint8_t>& solve = s.dc->solve_cell.data;
  const DensityCorrectionSettings& dc = s.config.density_correction;
  const bool two_sided = dc.sides == DensitySides::two_sided;
  const Dims d = s.cells;
  long count = 0;  // an integer sum and a logical or: the same in any order
  int above_resample = 0;
#pragma omp parallel for num_threads(s.threads) schedule(dynamic, 1) reduction(+ : count) \
    reduction(| : above_resample) if (worth_a_region(s.threads, d.size()))
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        bool in = s.cell_type[c] == kFluid;
        const bool under_dense = two_sided && s.density[c] < 1.0f;
        const std::uint8_t open = in && (ws || under_dense) ? open_neighbours(s, i, j, k) : 0;
        if (in && under_dense) in = !touches_air(s, c, open);
        solve[c] = in;
        count += in;
        above_resample |= int(in && double(s.density[c]) > dc.resample_above);  // resample_degenerate_cells' test
        if (ws && in) write_equation(s, *ws, c, open);
      }
  if (dc.scope != DensityScope::local) return {count, above_resample != 0};
  restrict_to_local_window(s);  // a subset: none to resample stays none
  return {long(std::count(solve.begin(), solve.end(), std::uint8_t{1})), above_resample != 0};
}

// The local scope's equations, on its restricted solve cells (a grid loop, as above).
void assemble_density_system(State& s, PoissonWorkspace& ws) {
  ws.reset(s.cells, 0.0);
  const Dims d = s.cells;
#pragma omp parallel for num_threads(s.threads) schedule(dynamic, 1) if (worth_a_region(s.threads, d.size()))
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        if (s.dc->solve_cell[c]) write_equation(s, ws, c, open_neighbours(s, i, j, k));
      }
}

// Loads the positions of particles only[first .. first + count) (or, without a
// list, of [first, first + count)) into x; the unused tail repeats the first
// particle, as load_batch does.
void load_listed_batch(const Particles& p, const std::vector<std::uint32_t>* only, std::size_t first, int count,
                       float (&x)[3][kBatch]) {
  const float* const position[3] = {p.pos(0), p.pos(1), p.pos(2)};
  if (!only) {
    load_batch(position, first, count, x);
    return;
  }
  for (int q = 0; q < kBatch; ++q) {
    const std::size_t n = (*only)[first + std::size_t(q < count ? q : 0)];
    for (int a = 0; a < 3; ++a) x[a][q] = position[a][n];
  }
}

// Moves the particles only[first .. first + lanes) (without a list, [first,
// first + lanes)) by -interp(grad q); returns the largest squared move of the
// batch (NaN if any is), as float, the precision the moves are taken in.
FLIPBENCH_KERNEL double displace_batch(State& s, const std::vector<std::uint32_t>* only, std::size_t first,
                                       int lanes) {
  Particles& p = s.particles;
  alignas(32) float x[3][kBatch], dx[3][kBatch];
  load_listed_batch(p, only, first, lanes, x);
  sample_faces(s.dc->displacement, s.inv_h, s.cells, x, dx);
  float largest = 0.0f;
  bool not_a_number = false;
  for (int l = 0; l < lanes; ++l) {
    const std::size_t n = first + std::size_t(l);
    const std::size_t q = only ? (*only)[n] : n;
    float moved[3];
    double length2 = 0.0;
    for (int a = 0; a < 3; ++a) {
      moved[a] = x[a][l] - dx[a][l];
      length2 += double(dx[a][l]) * dx[a][l];
    }
    const float moved2 = float(length2);
    largest = moved2 > largest ? moved2 : largest;
    not_a_number = not_a_number || moved2 != moved2;
    keep_particle_inside(s, moved, nullptr);
    for (int a = 0; a < 3; ++a) p.pos(a)[q] = moved[a];
  }
  return not_a_number ? std::numeric_limits<double>::quiet_NaN() : double(largest);
}

// Batches of one block of the largest-move reduction: 512 x kBatch = 4,096
// particles, so a block's maximum is kept per block and the blocks' in order
// (a maximum is the same in any order; the order only picks which NaN).
constexpr std::size_t kBatchesPerBlock = kReductionBlock / kBatch;

// Moves every particle (or those of `only`) by -interp(grad q), kBatch at a
// time (stencil_batch.hpp: the same samples bit for bit); returns the largest
// move [m] before the particles are kept inside, taken batch by batch in the
// same pass (no per-particle scratch, and no second region for the maximum). With `left`, the same region then
// checks, once every batch has moved, whether the particles still lie in their
// sorted tiles (check_sorted_slabs_in_team, sort.cpp): one region to wake
// instead of two.
double displace_particles(State& s, const std::vector<std::uint32_t>* only, std::atomic<bool>* left) {
  const std::size_t count = only ? only->size() : s.particles.count;
  const std::size_t batches = (count + kBatch - 1) / kBatch;
  const std::size_t blocks = (batches + kBatchesPerBlock - 1) / kBatchesPerBlock;
  std::vector<double>& largest = reduction_scratch(blocks);
  const long block_count = long(blocks);
  const bool parallel = s.threads > 1 && batches >= kMinParallelItems / kBatch;
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (parallel)
  {
#pragma omp for schedule(dynamic, 1) nowait
    for (long k = 0; k < block_count; ++k) {
      double m = 0.0;
      const std::size_t end = std::min(batches, std::size_t(k + 1) * kBatchesPerBlock);
      for (std::size_t b = std::size_t(k) * kBatchesPerBlock; b < end; ++b) {
        const std::size_t first = b * kBatch;
        m = max_keeping_nan(m, displace_batch(s, only, first, int(std::min<std::size_t>(kBatch, count - first))));
      }
      largest[std::size_t(k)] = m;
    }
    if (left) {
      team.wait();
      check_sorted_slabs_in_team(s, *left);
    }
  }
  double m = 0.0;
  for (double block : largest) m = max_keeping_nan(m, block);
  return std::sqrt(m);
}

// One pass: threshold, solve cells, resampling, density solve and moves, from
// the density and cell types stage 1 (or the previous pass's re-estimate) left.
// Returns false when it moved nothing (not triggered, or q = 0).
bool correct_density_once(State& s, bool first) {
  StepStats& st = s.stats;
  const DensityCorrectionSettings& dc = s.config.density_correction;
  const long over = mark_cells_over_threshold(s, s.dc->triggered);
  const bool triggered = dc.mode == DensityMode::always || (dc.mode == DensityMode::adaptive && over > 0);
  const bool local = dc.scope == DensityScope::local;
  SolveCells solve;
  if (triggered) {
    PoissonWorkspace& ws = poisson_workspace(s);
    if (!local) ws.reset(s.cells, 0.0);  // the global scope's equations are written as its cells are selected
    solve = select_solve_cells(s, local ? nullptr : &ws);
  }
  if (first) {  // the step's trigger and solve set are those of its first pass
    st.dc_cells_over = over;
    st.dc_triggered = triggered;
    st.dc_solve_cells = solve.count;
  }
  if (!triggered) return false;
  if (dc.resample && solve.any_to_resample) {  // else its pass over the cells would find none
    const long resampled = resample_degenerate_cells(s);
    st.dc_resampled_cells += resampled;
    if (resampled > 0) {
      s.sort.max_speed_current = false;  // resampled particles take the grid velocity
      s.sort.valid = particles_stay_in_sorted_slabs(s);
      s.grid_velocity_at_particle_valid = false;
    }
  }
  PoissonWorkspace& ws = poisson_workspace(s);
  if (local) assemble_density_system(s, ws);
  ws.finalize(s.threads);
  const SolveResult result = solve_pcg(ws, SolveKind::density, dc.solve, s.threads);
  st.dc_iterations += result.iterations;
  st.dc_residual = result.residual;
  if (result.iterations == 0) return false;  // q = 0: nothing moves
  for (Field<float>& f : s.dc->displacement) f.fill(0.0f);
  subtract_cell_gradient(s, ws.x, -1.0, s.dc->displacement);
  // The moves are small (mostly under a cell): usually P2G can skip its re-sort.
  double moved = 0.0;
  if (local) {
    moved = displace_particles(s, &list_window_particles(s), nullptr) / s.h;
    s.sort.valid = window_particles_stay_near_their_cells(s) || particles_stay_in_sorted_slabs(s);
  } else {
    std::atomic<bool> left{false};
    const bool was_sorted = s.sort.valid;  // else (resampling moved some out) the check answers false
    moved = displace_particles(s, nullptr, was_sorted ? &left : nullptr) / s.h;
    s.sort.valid = was_sorted && !left.load();
  }
  st.dc_max_displacement = max_keeping_nan(st.dc_max_displacement, moved);  // a NaN move stays visible
  s.grid_velocity_at_particle_valid = false;
  return true;
}

}  // namespace

// `passes` corrections, each from a fresh stage-1 estimate of the moved
// particles (docs/method.md stage 2): one linearized pass removes only part of
// a cell-sized excess, because the splat spreads a cell's volume change over
// its neighbours.
void correct_density(State& s) {
  StepStats& st = s.stats;  // the sums and maxima over passes start afresh (run_stage too)
  st.dc_iterations = 0;
  st.dc_resampled_cells = 0;
  st.dc_residual = 0.0;
  st.dc_max_displacement = 0.0;
  const int passes = s.config.density_correction.passes;
  for (int pass = 0; pass < passes; ++pass) {
    if (pass > 0) density_estimate_stage(s);
    if (!correct_density_once(s, pass == 0)) break;
  }
}

}  // namespace flipcore
