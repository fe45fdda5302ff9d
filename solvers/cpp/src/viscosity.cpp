// Optional effect `viscosity`: grid diffusion of each face component over its
// fluid-adjacent faces, zero gradient towards every other face except the ghost
// -u beyond a no-slip wall (docs/method.md, walls.hpp).
#include <cmath>

#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "parallel.hpp"
#include "walls.hpp"

namespace flipcore {
namespace {

// Unknown faces and, for each, which neighbours (+-1 along x, y, z) are unknowns.
void mark_unknown_faces(const State& s, int a, PoissonWorkspace& ws) {
  const Dims d = face_dims(s.cells, a);
  const std::uint8_t* flags = s.face_flags[a].data.data();
  for (std::size_t f = 0; f < d.size(); ++f) ws.unknown[f] = (flags[f] & kFaceFluidAdjacent) ? 1 : 0;
  parallel_planes(d.nz, std::size_t(d.nx) * d.ny, s.threads, [&](int k) {
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t f = d.index(i, j, k);
        if (!ws.unknown[f]) continue;
        const int at[3] = {i, j, k};
        std::uint8_t open = 0;
        for (int b = 0; b < 3; ++b) {
          if (at[b] > 0 && ws.unknown[f - d.stride(b)]) open |= neighbour_bit(b, 0);
          if (at[b] + 1 < d.extent(b) && ws.unknown[f + d.stride(b)]) open |= neighbour_bit(b, 1);
        }
        ws.open[f] = open;
      }
  });
}

// Per unknown (ws.cells order): the ghosts it sees, in s.viscosity_ghosts (reused
// across steps); empty when all walls are free slip.
const std::vector<std::uint8_t>& ghost_counts(State& s, int a, const PoissonWorkspace& ws) {
  std::vector<std::uint8_t>& counts = s.viscosity_ghosts;
  counts.clear();
  if (!has_no_slip_walls(s.config) && !s.has_obstacle_ghosts) return counts;
  const Dims d = ws.dims;
  // Room for every face of the component, so a growing fluid region does not
  // reallocate it in a later step (ws.cells.size() <= d.size()).
  counts.reserve(d.size());
  counts.resize(ws.cells.size());
  parallel_for(ws.cells.size(), s.threads, [&](std::size_t m) {
    const std::size_t f = ws.cells[m];
    const int i = int(f % std::size_t(d.nx)), j = int((f / std::size_t(d.nx)) % std::size_t(d.ny));
    const int k = int(f / (std::size_t(d.nx) * std::size_t(d.ny)));
    counts[m] = std::uint8_t(ghost_neighbours(s, a, i, j, k));
  });
  return counts;
}

int diffuse_implicit(State& s, int a, double nu_dt_over_h2) {
  PoissonWorkspace& ws = poisson_workspace(s);
  const double shift = 1.0 / nu_dt_over_h2;  // (h^2 / (nu dt)) u* + L u* = (h^2 / (nu dt)) u
  ws.reset(face_dims(s.cells, a), shift);
  mark_unknown_faces(s, a, ws);
  float* u = s.velocity[a].data.data();
  for (std::size_t f = 0; f < ws.unknown.size(); ++f)
    if (ws.unknown[f]) ws.b[f] = shift * u[f];
  ws.finalize(s.threads);
  // A ghost -u at distance h: (u - (-u)) puts 2 on the diagonal per ghost.
  const std::vector<std::uint8_t>& ghosts = ghost_counts(s, a, ws);
  for (std::size_t m = 0; m < ghosts.size(); ++m) ws.diagonal[m] += 2.0 * ghosts[m];
  const SolveResult result = solve_pcg(ws, SolveKind::viscosity, s.config.viscosity_solve, s.threads);
  if (result.iterations > 0)
    for (std::uint32_t f : ws.cells) u[f] = float(ws.x[f]);
  return result.iterations;
}

void diffuse_explicit(State& s, int a, double nu_dt_over_h2) {
  PoissonWorkspace& ws = poisson_workspace(s);
  // Any positive shift: a zero one would pin a closed system's first unknown
  // (poisson.cpp), freezing that face; the explicit update reads only couplings.
  ws.reset(face_dims(s.cells, a), 1.0);
  mark_unknown_faces(s, a, ws);
  ws.finalize(s.threads);
  const std::vector<std::uint8_t>& ghosts = ghost_counts(s, a, ws);
  // A ghost side adds 2 to the diagonal and no off-diagonal, so the Gershgorin
  // bound 2 * 6 of the operator, and the sub-step count, stay as without ghosts.
  const int substeps = std::max(1, int(std::ceil(6.0 * nu_dt_over_h2)));
  const double rate = nu_dt_over_h2 / substeps;
  const Dims d = ws.dims;
  float* u = s.velocity[a].data.data();
  std::vector<float>& next = s.viscosity_next;
  next.assign(u, u + d.size());
  for (int n = 0; n < substeps; ++n) {
    parallel_for(ws.cells.size(), s.threads, [&](std::size_t m) {
      const std::size_t f = ws.cells[m];
      double lap = 0.0;
      for (int b = 0; b < 3; ++b) {
        if (ws.coupled(m, b, 0)) lap += double(u[f - d.stride(b)]) - u[f];
        if (ws.coupled(m, b, 1)) lap += double(u[f + d.stride(b)]) - u[f];
      }
      if (!ghosts.empty()) lap -= 2.0 * ghosts[m] * double(u[f]);
      next[f] = float(u[f] + rate * lap);
    });
    for (std::uint32_t f : ws.cells) u[f] = next[f];
  }
}

}  // namespace

void apply_viscosity(State& s) {
  const double nu_dt_over_h2 = s.config.viscosity * s.dt / (s.h * s.h);
  s.stats.viscosity_iterations = 0;
  if (!(nu_dt_over_h2 > 0.0)) return;
  for (int a = 0; a < 3; ++a) {
    if (s.config.viscosity_method == ViscosityMethod::implicit)
      s.stats.viscosity_iterations += diffuse_implicit(s, a, nu_dt_over_h2);
    else
      diffuse_explicit(s, a, nu_dt_over_h2);
  }
}

}  // namespace flipcore
