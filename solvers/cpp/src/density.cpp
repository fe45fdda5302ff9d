// Stage 1: particle counts, cell types and the density splat rho_i / rho0.
#include "flipcore/stages.hpp"
#include "interpolation.hpp"
#include "parallel.hpp"
#include "scatter.hpp"

namespace flipcore {

void classify_cells(State& s) {
  const CellSort& sort = s.sort;
  const std::array<int, 3>& ax = sort.key_axes;
  const int n0 = s.cells.extent(ax[0]), n1 = s.cells.extent(ax[1]);
  const Dims d = s.cells;
  parallel_planes(d.nz, std::size_t(d.nx) * d.ny, s.threads, [&](int k) {
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const int c[3] = {i, j, k};
        const std::size_t key = std::size_t(c[ax[0]]) + std::size_t(n0) * (c[ax[1]] + std::size_t(n1) * c[ax[2]]);
        const std::size_t cell = d.index(i, j, k);
        const std::int32_t count = std::int32_t(sort.bucket_start[key + 1] - sort.bucket_start[key]);
        s.particle_count[cell] = count;
        s.cell_type[cell] = s.obstacle_cell[cell] ? kSolid : (count > 0 ? kFluid : kAir);
      }
  });
  for (int a = 0; a < 3; ++a) {
    const Dims f = face_dims(d, a);
    const std::ptrdiff_t below = d.stride(a);
    std::uint8_t* flags = s.face_flags[a].data.data();
    parallel_planes(f.nz, std::size_t(f.nx) * f.ny, s.threads, [&](int k) {
      for (int j = 0; j < f.ny; ++j)
        for (int i = 0; i < f.nx; ++i) {
          std::uint8_t& flag = flags[f.index(i, j, k)];
          flag &= std::uint8_t(~kFaceFluidAdjacent);
          if (flag & kFaceSolid) continue;  // interior face: both cells exist
          const std::size_t upper = d.index(i, j, k);
          if (s.cell_type[upper] == kFluid || s.cell_type[upper - below] == kFluid) flag |= kFaceFluidAdjacent;
        }
    });
  }
  s.classified = true;
}

// The cell-centre weights of one axis. A weight on a node beyond a domain wall
// falls on the clamped node, the wall cell itself: folding it back is the splat of
// the particle's mirror image in the wall (docs/method.md stage 1), so the wall
// reads as liquid exactly as far as the particles next to it reach.
struct DensityAxis {
  AxisWeight nodes;  // clamped indices as everywhere
  double lower, upper;
};

inline DensityAxis density_axis(float x_over_h, int n) {
  const AxisWeight w = axis_weight(x_over_h, 0.5f, n);
  return {w, 1.0 - double(w.f), double(w.f)};
}

void estimate_density(State& s) {
  const Particles& p = s.particles;
  double* sum = s.weight_sum.data.data();
  s.weight_sum.fill(0.0);
  for_each_slab_colored(s, [&](std::size_t begin, std::size_t end) {
    for (std::size_t q = begin; q < end; ++q) {
      DensityAxis w[3];
      for (int a = 0; a < 3; ++a) w[a] = density_axis(p.pos(a)[q] * s.inv_h, s.cells.extent(a));
      const Corners c = corners(s.cells, w[0].nodes, w[1].nodes, w[2].nodes);
      // float64 products, added in corner order (x fastest).
      const double wy[2] = {w[1].lower, w[1].upper}, wz[2] = {w[2].lower, w[2].upper};
      for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 2; ++y) {
          const double wyz = wy[y] * wz[z];
          double* row = sum + c.base + (y ? c.dy : 0) + (z ? c.dz : 0);
          row[0] += w[0].lower * wyz;
          row[c.dx] += w[0].upper * wyz;
        }
    }
  });
  const double inv_n = 1.0 / s.config.particles_per_cell;
  parallel_for(s.cells.size(), s.threads, [&](std::size_t i) {
    const std::uint8_t type = s.cell_type[i];
    const double ghost = type == kFluid ? double(s.ghost_density[i]) : 0.0;
    s.density[i] = type == kSolid ? 0.0f : float(sum[i] * inv_n + ghost);
  });
}

void density_estimate_stage(State& s) {
  sort_particles_by_cell(s);
  classify_cells(s);
  estimate_density(s);
}
}  // namespace flipcore
