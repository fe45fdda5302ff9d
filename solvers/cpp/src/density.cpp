// Stage 1: particle counts, cell types and the density splat rho_i / rho0.
#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "interpolation.hpp"
#include "parallel.hpp"
#include "scatter.hpp"
#include "stencil_batch.hpp"

namespace flipcore {

namespace {

// Inside a parallel region: N_i and the cell types, then (after the barrier:
// a face reads the cells on both sides) the fluid-adjacent face flags; the
// face loops do not wait for each other, the caller's next barrier ends them.
// The arrays are local pointers and the key a local SortKey: the byte-wide
// stores could alias anything reached through the state, which GCC then
// reloaded per cell.
void classify_in_team(State& s, StageTeam& team) {
  const Dims d = s.cells;
  const SortKey key_of(s);
  const std::uint32_t* bucket_start = s.sort.bucket_start.data();
  const std::uint8_t* obstacle = s.obstacle_cell.data.data();
  std::int32_t* particle_count = s.particle_count.data.data();
  std::uint8_t* cell_type = s.cell_type.data.data();
  team_for(std::size_t(d.nz), team, [&](std::size_t k) {
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const int c[3] = {i, j, int(k)};
        const std::size_t key = key_of(c);
        const std::size_t cell = d.index(i, j, int(k));
        const std::int32_t count = std::int32_t(bucket_start[key + 1] - bucket_start[key]);
        particle_count[cell] = count;
        cell_type[cell] = obstacle[cell] ? kSolid : (count > 0 ? kFluid : kAir);
      }
  });
  for (int a = 0; a < 3; ++a) {
    const Dims f = face_dims(d, a);
    const std::ptrdiff_t below = d.stride(a);
    std::uint8_t* flags = s.face_flags[a].data.data();
    team_for_nowait(std::size_t(f.nz), [&](std::size_t k) {
      for (int j = 0; j < f.ny; ++j)
        for (int i = 0; i < f.nx; ++i) {
          std::uint8_t& flag = flags[f.index(i, j, int(k))];
          flag &= std::uint8_t(~kFaceFluidAdjacent);
          if (flag & kFaceSolid) continue;  // interior face: both cells exist
          const std::size_t upper = d.index(i, j, int(k));
          if (cell_type[upper] == kFluid || cell_type[upper - below] == kFluid) flag |= kFaceFluidAdjacent;
        }
    });
  }
}

bool density_in_parallel(const State& s) {
  return scatter_in_parallel(s) || worth_a_region(s.threads, s.cells.size());
}

}  // namespace

void classify_cells(State& s) {
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (worth_a_region(s.threads, s.cells.size()))
  classify_in_team(s, team);
  s.classified = true;
}

namespace {

// The cell-centre weights of one axis for a batch of particles. A weight on a
// node beyond a domain wall falls on the clamped node, the wall cell itself:
// folding it back is the splat of the particle's mirror image in the wall
// (docs/method.md stage 1), so the wall reads as liquid exactly as far as the
// particles next to it reach.
struct DensityAxisBatch {
  AxisBatch nodes;  // clamped indices as everywhere
  alignas(32) double lower[kBatch];
  alignas(32) double upper[kBatch];
};

inline void density_axis_batch(const float* x, float inv_h, int n, DensityAxisBatch& w) {
  axis_batch(x, inv_h, 0.5f, n, w.nodes);
  for (int q = 0; q < kBatch; ++q) {
    w.lower[q] = 1.0 - double(w.nodes.f[q]);
    w.upper[q] = double(w.nodes.f[q]);
  }
}

FLIPBENCH_KERNEL void splat_batch(const State& s, double* sum, std::size_t begin, int count) {
  const Particles& p = s.particles;
  const float* const axis[3] = {p.pos(0), p.pos(1), p.pos(2)};
  alignas(32) float x[3][kBatch];
  load_batch(axis, begin, count, x);
  DensityAxisBatch w[3];
  for (int a = 0; a < 3; ++a) density_axis_batch(x[a], s.inv_h, s.cells.extent(a), w[a]);
  CornerBatch corner;
  corner_batch(s.cells, w[0].nodes, w[1].nodes, w[2].nodes, corner);
  for (int q = 0; q < count; ++q) {
    const Corners c = corner.at(q);
    // float64 products, added in corner order (x fastest).
    const double wx[2] = {w[0].lower[q], w[0].upper[q]};
    const double wy[2] = {w[1].lower[q], w[1].upper[q]}, wz[2] = {w[2].lower[q], w[2].upper[q]};
    for (int z = 0; z < 2; ++z)
      for (int y = 0; y < 2; ++y) {
        const double wyz = wy[y] * wz[z];
        double* row = sum + c.base + (y ? c.dy : 0) + (z ? c.dz : 0);
        row[0] += wx[0] * wyz;
        row[c.dx] += wx[1] * wyz;
      }
  }
}

}  // namespace

namespace {

// Inside a parallel region, without a barrier: zeroes the weight sums.
void zero_weight_sums_in_team(State& s) {
  double* sum = s.weight_sum.data.data();
  team_for_nowait(s.cells.size(), [&](std::size_t i) { sum[i] = 0.0; });
}

// Inside a parallel region, after a barrier that follows the zeroing and the
// classification: splats the tiles colour by colour, then turns the sums into
// rho/rho0 (the region's end waits for it).
void splat_in_team(State& s, StageTeam& team) {
  double* sum = s.weight_sum.data.data();
  scatter_tiles(s, team, [&](std::size_t begin, std::size_t end) {
    for_each_batch(begin, end, [&](std::size_t first, int count) { splat_batch(s, sum, first, count); });
  });
  const double inv_n = 1.0 / s.config.particles_per_cell;
  team_for_nowait(s.cells.size(), [&](std::size_t i) {
    const std::uint8_t type = s.cell_type[i];
    const double ghost = type == kFluid ? double(s.ghost_density[i]) : 0.0;
    s.density[i] = type == kSolid ? 0.0f : float(sum[i] * inv_n + ghost);
  });
}

}  // namespace

void estimate_density(State& s) {
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (density_in_parallel(s))
  {
    zero_weight_sums_in_team(s);
    team.wait();
    splat_in_team(s, team);
  }
}

// The sort, the classification and the splat in one parallel region (a
// region costs tens of microseconds to wake on two threads): the sort's last
// copy back and the zeroing end at the classification's cell-loop barrier,
// which also comes before the splat reads N_i's cells.
void density_estimate_stage(State& s) {
  SortPass pass;
  begin_sort(s, pass);
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (density_in_parallel(s))
  {
    sort_in_team(s, pass, team);
    zero_weight_sums_in_team(s);
    classify_in_team(s, team);
    splat_in_team(s, team);
  }
  end_sort(s, pass);
  s.classified = true;
}
}  // namespace flipcore
