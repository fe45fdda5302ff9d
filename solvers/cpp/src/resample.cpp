// Stage 2, before the solve: resampling of degenerate cells (docs/method.md
// stage 2). A cell far above rest density may hold particles stacked on one
// spot, which no displacement field can separate; its particles are re-placed
// one per sub-cell of a k x k x k sub-lattice of the cell (k^3 >= N_i),
// jittered, shifted so the cell's centre of mass does not move, and take the
// grid velocity there as G2P samples it (no-slip walls' ramp included). The
// random numbers come from a counter-based hash of (case seed, step, cell,
// rank), so both solvers and any thread count give the same positions.
// Particles are never added or removed.
#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "interpolation.hpp"
#include "walls.hpp"

namespace flipcore {
namespace {

constexpr double kSubcellJitter = 0.5;  // jitter amplitude [fraction of a sub-cell]

// splitmix64's finalizer of x + the golden-ratio increment.
std::uint64_t mix(std::uint64_t x) {
  std::uint64_t z = x + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

double unit_interval(std::uint64_t bits) { return double(bits >> 11) * (1.0 / 9007199254740992.0); }

int sublattice_size(std::int32_t count) {
  int k = 1;
  while (std::int64_t(k) * k * k < count) ++k;
  return k;
}

// Row range of the particles of cell (i, j, k) in the sorted arrays.
std::pair<std::uint32_t, std::uint32_t> cell_rows(const State& s, const int c[3]) {
  const std::size_t key = sort_key(s, c);
  return {s.sort.bucket_start[key], s.sort.bucket_start[key + 1]};
}

// The grid velocity (and APIC's c_p) at x as G2P samples it, with the no-slip
// domain walls' ramp (walls.hpp).
void sample_velocity(const State& s, const float x[3], float v[3], float affine[3][3]) {
  const Stencil st = make_stencil(x, s.inv_h, s.cells);
  const bool walls = has_no_slip_walls(s.config);
  float w[3] = {1.0f, 1.0f, 1.0f}, dw[9] = {};
  if (walls) {
    tangential_wall_factors(s, x, w);
    if (affine) tangential_wall_factor_gradient(s, x, dw);
  }
  for (int a = 0; a < 3; ++a) {
    const Corners c = corners(s.velocity[a].dims, st.along(a, 0), st.along(a, 1), st.along(a, 2));
    const CornerValues n = load_corners(s.velocity[a].data.data(), c);
    const float free_slip = interpolate(n, c);
    v[a] = free_slip * w[a];
    if (!affine) continue;
    interpolant_gradient(n, c, s.inv_h, affine[a]);
    if (walls)  // the gradient of w I(u): w grad I(u) + I(u) grad w
      for (int b = 0; b < 3; ++b) affine[a][b] = affine[a][b] * w[a] + free_slip * dw[3 * a + b];
  }
}

void resample_cell(State& s, const int cell[3], std::uint64_t cell_key, std::vector<std::uint32_t>& rows,
                   std::vector<std::uint32_t>& order) {
  Particles& p = s.particles;
  const auto [begin, end] = cell_rows(s, cell);
  rows.clear();
  for (std::uint32_t q = begin; q < end; ++q) rows.push_back(q);
  std::sort(rows.begin(), rows.end(), [&](std::uint32_t a, std::uint32_t b) { return p.id[a] < p.id[b]; });
  const int k = sublattice_size(std::int32_t(rows.size()));
  const std::uint32_t subcells = std::uint32_t(k) * k * k;
  // A random order of the sub-cells: sorted by their hash, ties by index.
  order.clear();
  for (std::uint32_t m = 0; m < subcells; ++m) order.push_back(m);
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    const std::uint64_t ha = mix(cell_key ^ a), hb = mix(cell_key ^ b);
    return ha < hb || (ha == hb && a < b);
  });
  // New position of rank r in cell units (computed twice rather than stored).
  auto placed = [&](std::size_t r, int a) {
    const std::uint32_t sub = order[r];
    const std::uint32_t coord[3] = {sub % k, (sub / k) % k, sub / (std::uint32_t(k) * k)};
    const double u = unit_interval(mix(cell_key ^ ((std::uint64_t(3 * r + a) + 1) << 32)));
    return cell[a] + (coord[a] + 0.5 + kSubcellJitter * (u - 0.5)) / k;
  };
  // Shifted so the cell's centre of mass stays put (resampling must not lift
  // a falling cloud back to the cell centre).
  double shift[3] = {0.0, 0.0, 0.0};
  for (std::size_t r = 0; r < rows.size(); ++r)
    for (int a = 0; a < 3; ++a) shift[a] += double(p.pos(a)[rows[r]]) / s.h - placed(r, a);
  const bool apic = !p.affine.empty();
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const std::uint32_t q = rows[r];
    float x[3];
    for (int a = 0; a < 3; ++a) x[a] = float((placed(r, a) + shift[a] / double(rows.size())) * s.h);
    keep_particle_inside(s, x, nullptr);
    float v[3], c[3][3];
    sample_velocity(s, x, v, apic ? c : nullptr);
    for (int a = 0; a < 3; ++a) {
      p.pos(a)[q] = x[a];
      p.vel(a)[q] = v[a];
      if (apic)
        for (int b = 0; b < 3; ++b) p.c(a, b)[q] = c[a][b];
    }
  }
}

}  // namespace

void reserve_resample_buffers(State& s) {
  // A cell holds at most every particle; its k^3 >= N sub-cells are fewer than N + 3 N^(2/3) + ...
  const std::size_t n = s.particles.count;
  const std::size_t k = std::size_t(sublattice_size(std::int32_t(n)));
  s.dc->resample_rows.reserve(n);
  s.dc->resample_order.reserve(k * k * k);
}

long resample_degenerate_cells(State& s) {
  const DensityCorrectionSettings& dc = s.config.density_correction;
  const Dims d = s.cells;
  const std::uint64_t step_key = mix(mix(s.config.seed) ^ std::uint64_t(s.step + 1));
  std::vector<std::uint32_t>& rows = s.dc->resample_rows;
  std::vector<std::uint32_t>& order = s.dc->resample_order;
  long resampled = 0;
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        if (!s.dc->solve_cell[c] || !(double(s.density[c]) > dc.resample_above)) continue;
        const int cell[3] = {i, j, k};
        resample_cell(s, cell, mix(step_key ^ std::uint64_t(c)), rows, order);
        ++resampled;
      }
  return resampled;
}

}  // namespace flipcore
