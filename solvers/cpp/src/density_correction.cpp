// Stage 2: Implicit Density Projection (thesis eqs. 17-19, Kugelstadt et al. 2021)
// with the adaptive threshold. Solves for q = (dt^2/rho0) p2 and moves particles
// by -grad q; velocities are left alone.
#include <algorithm>
#include <cmath>

#include "dispatch.hpp"
#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "parallel.hpp"
#include "stencil_batch.hpp"

namespace flipcore {
namespace {

// An under-dense cell touching air is left out in two_sided mode (Kugelstadt et
// al.): its particles are not pulled in towards the liquid, so a free surface is
// not sucked together; it then acts as air (q = 0).
bool under_dense_surface_cell(const State& s, int i, int j, int k) {
  const std::size_t c = s.cells.index(i, j, k);
  if (!(s.density[c] < 1.0f)) return false;
  const std::uint8_t open = open_neighbours(s, i, j, k);
  for (int a = 0; a < 3; ++a)
    for (int up = 0; up < 2; ++up) {
      if (!(open & neighbour_bit(a, up))) continue;
      const std::ptrdiff_t st = s.cells.stride(a);
      if (s.cell_type[up ? c + st : c - st] == kAir) return true;
    }
  return false;
}

// Marks the solve cells and returns how many there are (before any pinning):
// FLUID cells, less (two_sided) the under-dense ones that touch air; `local`
// keeps only those near a triggered cell (local_scope.cpp).
long select_solve_cells(State& s) {
  std::vector<std::uint8_t>& solve = s.dc->solve_cell.data;
  const DensityCorrectionSettings& dc = s.config.density_correction;
  const bool two_sided = dc.sides == DensitySides::two_sided;
  const Dims d = s.cells;
  long count = 0;  // an integer sum: the same in any order
#pragma omp parallel for num_threads(s.threads) schedule(dynamic, 1) reduction(+ : count) \
    if (worth_a_region(s.threads, s.particles.count))
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        bool in = s.cell_type[c] == kFluid;
        if (in && two_sided) in = !under_dense_surface_cell(s, i, j, k);
        solve[c] = in;
        count += in;
      }
  if (dc.scope != DensityScope::local) return count;
  restrict_to_local_window(s);
  return long(std::count(solve.begin(), solve.end(), std::uint8_t{1}));
}

// The per-cell right-hand side h^2 * clamp(rho_i/rho0 - 1, -c, c) (two_sided)
// or h^2 * min(max(0, rho_i/rho0 - 1), c) (compress_only): the density equation's
// clamp(1 - rho/rho0, -c, c) with the sign of the matrix below.
double density_error(double ratio, const DensityCorrectionSettings& dc) {
  const double excess = ratio - 1.0;
  const double lower = dc.sides == DensitySides::two_sided ? -dc.max_error : 0.0;
  return std::min(std::max(excess, lower), dc.max_error);
}

// sum over non-solid neighbours of (q_i - q_n) = h^2 * density_error(rho_i/rho0).
void assemble_density_system(State& s, PoissonWorkspace& ws) {
  ws.reset(s.cells, 0.0);
  const Dims d = s.cells;
  const double h2 = s.h * s.h;
  const DensityCorrectionSettings& dc = s.config.density_correction;
#pragma omp parallel for num_threads(s.threads) schedule(dynamic, 1) if (worth_a_region(s.threads, s.particles.count))
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        if (!s.dc->solve_cell[c]) continue;
        ws.unknown[c] = 1;
        ws.open[c] = open_neighbours(s, i, j, k);
        ws.b[c] = h2 * density_error(double(s.density[c]), dc);
      }
  ws.finalize(s.threads);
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
// first + lanes)) by -interp(grad q) and records each one's squared move.
FLIPBENCH_KERNEL void displace_batch(State& s, const std::vector<std::uint32_t>* only, std::size_t first,
                                     int lanes) {
  Particles& p = s.particles;
  alignas(32) float x[3][kBatch], dx[3][kBatch];
  load_listed_batch(p, only, first, lanes, x);
  sample_faces(s.dc->displacement, s.inv_h, s.cells, x, dx);
  for (int l = 0; l < lanes; ++l) {
    const std::size_t n = first + std::size_t(l);
    const std::size_t q = only ? (*only)[n] : n;
    float moved[3];
    double length2 = 0.0;
    for (int a = 0; a < 3; ++a) {
      moved[a] = x[a][l] - dx[a][l];
      length2 += double(dx[a][l]) * dx[a][l];
    }
    s.dc->move_length[n] = float(length2);
    keep_particle_inside(s, moved, nullptr);
    for (int a = 0; a < 3; ++a) p.pos(a)[q] = moved[a];
  }
}

// Moves every particle (or those of `only`) by -interp(grad q), kBatch at a
// time (stencil_batch.hpp: the same samples bit for bit); returns the largest
// move [m] before the particles are kept inside.
double displace_particles(State& s, const std::vector<std::uint32_t>* only) {
  std::vector<float>& moved_by = s.dc->move_length;
  const std::size_t count = only ? only->size() : s.particles.count;
  moved_by.resize(s.particles.count);  // sized once, whatever `only` holds
  // The largest move as parallel_max finds it (per 4096-particle block, then
  // the blocks in order), in the same region as the moves.
  const std::size_t blocks = (count + kReductionBlock - 1) / kReductionBlock;
  std::vector<double>& partial = reduction_scratch(blocks);
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (worth_a_region(s.threads, count))
  {
    team_for((count + kBatch - 1) / kBatch, team, [&](std::size_t b) {
      const std::size_t first = b * kBatch;
      displace_batch(s, only, first, int(std::min<std::size_t>(kBatch, count - first)));
    });
    team_for_nowait(blocks, [&](std::size_t b) {
      double m = 0.0;
      for (std::size_t n = b * kReductionBlock; n < std::min(count, (b + 1) * kReductionBlock); ++n) {
        const double t = moved_by[n];
        if (!(t <= m)) m = t;  // keeps NaN, as parallel_max does
      }
      partial[b] = m;
    });
  }
  double largest = 0.0;
  for (double m : partial)
    if (!(m <= largest)) largest = m;
  return std::sqrt(largest);
}

}  // namespace

void correct_density(State& s) {
  StepStats& st = s.stats;
  const DensityCorrectionSettings& dc = s.config.density_correction;
  st.dc_cells_over = mark_cells_over_threshold(s, s.dc->triggered);
  st.dc_triggered = dc.mode == DensityMode::always || (dc.mode == DensityMode::adaptive && st.dc_cells_over > 0);
  if (!st.dc_triggered) return;
  st.dc_solve_cells = select_solve_cells(s);
  if (dc.resample) {
    st.dc_resampled_cells = resample_degenerate_cells(s);
    if (st.dc_resampled_cells > 0) {
      s.sort.valid = particles_stay_in_sorted_slabs(s);
      s.grid_velocity_at_particle_valid = false;
    }
  }
  PoissonWorkspace& ws = poisson_workspace(s);
  assemble_density_system(s, ws);
  const SolveResult result = solve_pcg(ws, SolveKind::density, dc.solve, s.threads);
  st.dc_iterations = result.iterations;
  st.dc_residual = result.residual;
  if (result.iterations == 0) return;  // q = 0: nothing moves
  for (Field<float>& f : s.dc->displacement) f.fill(0.0f);
  subtract_cell_gradient(s, ws.x, -1.0, s.dc->displacement);
  const bool local = dc.scope == DensityScope::local;
  st.dc_max_displacement = displace_particles(s, local ? &list_window_particles(s) : nullptr) / s.h;
  // The moves are small (mostly under a cell): usually P2G can skip its re-sort.
  s.sort.valid = (local && window_particles_stay_near_their_cells(s)) || particles_stay_in_sorted_slabs(s);
  s.grid_velocity_at_particle_valid = false;
}

}  // namespace flipcore
