// Stage 5: pressure projection on FLUID cells (p = 0 in air, Neumann at solids).
#include <cmath>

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

void assemble_pressure(State& s, PoissonWorkspace& ws) {
  ws.reset(s.cells, 0.0);
  const double scale = -(s.config.density / s.dt) * s.h;  // h^2 * (-(rho0/dt) * outflow / h)
  const Dims d = s.cells;
  parallel_planes(d.nz, std::size_t(d.nx) * d.ny, s.threads, [&](int k) {
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        if (s.cell_type[c] != kFluid) continue;
        ws.unknown[c] = 1;
        ws.open[c] = open_neighbours(s, i, j, k);
        ws.b[c] = scale * net_outflow(s, i, j, k);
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
void subtract_cell_gradient(State& s, const std::vector<double>& q, double factor, FaceFields& target) {
  const Dims d = s.cells;
  const double scale = factor / s.h;
  for (int a = 0; a < 3; ++a) {
    const Dims f = face_dims(d, a);
    const std::ptrdiff_t below = d.stride(a);
    const std::uint8_t* flags = s.face_flags[a].data.data();
    float* u = target[a].data.data();
    parallel_planes(f.nz, std::size_t(f.nx) * f.ny, s.threads, [&](int k) {
      for (int j = 0; j < f.ny; ++j)
        for (int i = 0; i < f.nx; ++i) {
          const std::size_t face = f.index(i, j, k);
          if (flags[face] & kFaceSolid) continue;
          const std::size_t upper = d.index(i, j, k);
          u[face] = float(u[face] - scale * (q[upper] - q[upper - below]));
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
  subtract_cell_gradient(s, ws.x, s.dt / s.config.density, s.velocity);
}

double max_fluid_divergence(const State& s) {
  double worst = 0.0;
  const Dims d = s.cells;
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i)
        if (s.cell_type[d.index(i, j, k)] == kFluid)
          worst = std::max(worst, std::abs(net_outflow(s, i, j, k)) / s.h);
  return worst;
}

}  // namespace flipcore
