// Stage 5: pressure projection on FLUID cells (p = 0 in air, Neumann at solids).
#include <cmath>

#include "dispatch.hpp"
#include "flipcore/stages.hpp"
#include "parallel.hpp"
#include "internal.hpp"
#include "poisson.hpp"

namespace flipcore {
namespace {

// Sum over axes of (face above - face below): h times the divergence of cell (i, j, k).
double net_outflow(const State& s, int i, int j, int k) {
  double sum = 0.0;
  for (int a = 0; a < 3; ++a) {
    int up[3] = {i, j, k};
    up[a] += 1;
    sum += double(s.velocity[a].at(up[0], up[1], up[2])) - double(s.velocity[a].at(i, j, k));
  }
  return sum;
}

// One box row of a face component: flags and velocities from the row's first
// face, and the distance to the face above each cell along the component's axis.
struct FaceRow {
  const std::uint8_t* flags;
  const float* u;
  std::ptrdiff_t up;
};

// The cells [0, count) of one box row: unknown, open neighbours and right-hand
// side, the operations of open_neighbours and scale * net_outflow, written for
// every cell without branches (a cell that is not fluid gets unknown 0, open
// 0 and b 0; finalize reads open and b on the unknowns only).
FLIPBENCH_KERNEL void assemble_row(const std::uint8_t* __restrict type, const FaceRow (&rows)[3], double scale,
                                   int count, std::uint8_t* __restrict unknown, std::uint8_t* __restrict open,
                                   double* __restrict b) {
  for (int i = 0; i < count; ++i) {
    const bool fluid = type[i] == kFluid;
    unsigned bits = 0;
    double outflow = 0.0;
    for (int a = 0; a < 3; ++a) {
      const FaceRow& f = rows[a];
      bits |= unsigned(!(f.flags[i] & kFaceSolid)) << (2 * a);
      bits |= unsigned(!(f.flags[i + f.up] & kFaceSolid)) << (2 * a + 1);
      outflow += double(f.u[i + f.up]) - double(f.u[i]);
    }
    unknown[i] = fluid;
    open[i] = fluid ? std::uint8_t(bits) : std::uint8_t(0);
    b[i] = fluid ? scale * outflow : 0.0;
  }
}

void assemble_pressure(State& s, PoissonWorkspace& ws) {
  ws.reset(s.cells, 0.0);
  const double scale = -(s.config.density / s.dt) * s.h;  // h^2 * (-(rho0/dt) * outflow / h)
  const Dims d = s.cells;
  parallel_planes(d.nz, std::size_t(d.nx) * d.ny, s.threads, [&](int k) {
    for (int j = 0; j < d.ny; ++j) {
      FaceRow rows[3];
      for (int a = 0; a < 3; ++a) {
        const Dims f = face_dims(d, a);
        const std::size_t first = f.index(0, j, k);
        rows[a] = {s.face_flags[a].data.data() + first, s.velocity[a].data.data() + first, f.stride(a)};
      }
      const std::size_t c = d.index(0, j, k);
      assemble_row(s.cell_type.data.data() + c, rows, scale, d.nx, ws.unknown.data() + c, ws.open.data() + c,
                   ws.b.data() + c);
    }
  });
  ws.finalize(s.threads);
}

}  // namespace

// Open neighbours of a cell: those across a non-solid face.
std::uint8_t open_neighbours(const State& s, int i, int j, int k) {
  std::uint8_t open = 0;
  for (int a = 0; a < 3; ++a) {
    int up[3] = {i, j, k};
    up[a] += 1;
    if (!(s.face_flags[a].at(i, j, k) & kFaceSolid)) open |= neighbour_bit(a, 0);
    if (!(s.face_flags[a].at(up[0], up[1], up[2]) & kFaceSolid)) open |= neighbour_bit(a, 1);
  }
  return open;
}

// Pressure-like systems share one workspace; it is created on first use only.
PoissonWorkspace& poisson_workspace(State& s) {
  if (!s.poisson) s.poisson = std::make_shared<PoissonWorkspace>();
  return *s.poisson;
}

// u -= factor * (q_b - q_a) / h on the faces selected by `mask` bits of the face flags.
namespace {

// u -= scale (q[upper] - q[upper - below]) on the non-solid faces [first, end)
// of one row, whose cells on both sides lie in the box: branch-free (a solid
// face keeps its u), so GCC vectorises it; the same operations per face.
FLIPBENCH_KERNEL void subtract_row(float* __restrict u, const std::uint8_t* __restrict flags,
                                   const double* __restrict q, std::ptrdiff_t below, double scale,
                                   std::size_t first_face, std::size_t first_cell, int count) {
  for (int i = 0; i < count; ++i) {
    const std::size_t face = first_face + std::size_t(i), upper = first_cell + std::size_t(i);
    const float updated = float(u[face] - scale * (q[upper] - q[std::ptrdiff_t(upper) - below]));
    u[face] = (flags[face] & kFaceSolid) ? u[face] : updated;
  }
}

}  // namespace

namespace {

// The per-row unknown bounds of `ws` when q is its solution (0 off its
// unknowns) on the cell box and scale > 0: a face between two cells of rows
// without an unknown then keeps its value bit for bit (u - scale * (0 - 0) is
// u - (+0), which is u for every u), so its row is skipped. Else nullptr.
const std::uint32_t* rows_to_skip(const State& s, const PoissonWorkspace* ws, const std::vector<double>& q,
                                  double scale) {
  const Dims d = s.cells;
  if (!ws || &q != &ws->x || !(scale > 0.0)) return nullptr;
  if (ws->dims.nx != d.nx || ws->dims.ny != d.ny || ws->dims.nz != d.nz) return nullptr;
  if (ws->row_first.size() != std::size_t(d.ny) * std::size_t(d.nz) + 1) return nullptr;
  return ws->row_first.data();
}

}  // namespace

void subtract_cell_gradient(State& s, const std::vector<double>& q, double factor, FaceFields& target,
                            const PoissonWorkspace* solved) {
  const Dims d = s.cells;
  const double scale = factor / s.h;
  const std::uint32_t* row_first = rows_to_skip(s, solved, q, scale);
  // Whether cell row (j, k) has no unknown (rows outside the box have none).
  const auto no_unknowns = [&](int j, int k) {
    if (j < 0 || j >= d.ny || k < 0 || k >= d.nz) return true;
    const std::size_t r = std::size_t(j) + std::size_t(d.ny) * std::size_t(k);
    return row_first[r + 1] == row_first[r];
  };
  for (int a = 0; a < 3; ++a) {
    const Dims f = face_dims(d, a);
    const std::ptrdiff_t below = d.stride(a);
    const std::uint8_t* flags = s.face_flags[a].data.data();
    float* u = target[a].data.data();
    // One face: the domain's boundary faces are solid, and their cells may lie
    // outside the box, so only the flag is read before them.
    const auto one_face = [&](int i, int j, int k) {
      const std::size_t face = f.index(i, j, k);
      if (flags[face] & kFaceSolid) return;
      const std::size_t upper = d.index(i, j, k);
      u[face] = float(u[face] - scale * (q[upper] - q[upper - below]));
    };
    parallel_planes(f.nz, std::size_t(f.nx) * f.ny, s.threads, [&](int k) {
      for (int j = 0; j < f.ny; ++j) {
        if (row_first && no_unknowns(j, k) && no_unknowns(a == 1 ? j - 1 : j, a == 2 ? k - 1 : k)) continue;
        const bool boundary_row = (a == 1 && (j == 0 || j == d.ny)) || (a == 2 && (k == 0 || k == d.nz));
        if (boundary_row) {
          for (int i = 0; i < f.nx; ++i) one_face(i, j, k);
        } else if (a == 0) {
          one_face(0, j, k);
          subtract_row(u, flags, q.data(), below, scale, f.index(1, j, k), d.index(1, j, k), d.nx - 1);
          one_face(d.nx, j, k);
        } else {
          subtract_row(u, flags, q.data(), below, scale, f.index(0, j, k), d.index(0, j, k), f.nx);
        }
      }
    });
  }
}

void project_pressure(State& s) {
  PoissonWorkspace& ws = poisson_workspace(s);
  assemble_pressure(s, ws);
  // The previous step's pressure (0 where a cell was not fluid): a fluid that
  // changes little between steps needs few iterations from there.
  const float* guess = s.config.pressure_warm_start ? s.pressure.data.data() : nullptr;
  const SolveResult result = solve_pcg(ws, SolveKind::pressure, s.config.pressure, s.threads, guess);
  s.stats.pressure_iterations = result.iterations;
  s.stats.pressure_residual = result.residual;
  parallel_for(s.cells.size(), s.threads, [&](std::size_t c) { s.pressure[c] = float(ws.x[c]); });
  // Only fluid-adjacent faces change: elsewhere both sides have p = 0.
  subtract_cell_gradient(s, ws.x, s.dt / s.config.density, s.velocity, &ws);
}

double max_fluid_divergence(const State& s) {
  double worst = 0.0;
  const Dims d = s.cells;
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i)
        if (s.projected_cell_type[d.index(i, j, k)] == kFluid)
          worst = std::max(worst, std::abs(net_outflow(s, i, j, k)) / s.h);
  return worst;
}

}  // namespace flipcore
