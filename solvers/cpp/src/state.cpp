#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "flipcore/state.hpp"
#include "flipcore/stats.hpp"
#include "internal.hpp"
#include "walls.hpp"

namespace flipcore {
namespace {

bool centre_inside(const SolidBox& box, const double centre[3]) {
  for (int a = 0; a < 3; ++a)
    if (!(box.min[a] <= centre[a] && centre[a] < box.max[a])) return false;
  return true;
}

void mark_obstacle_cells(State& s) {
  s.obstacle_cell = Field<std::uint8_t>(s.cells, 0);
  s.no_slip_cell = Field<std::uint8_t>(s.cells, 0);
  for (int k = 0; k < s.cells.nz; ++k)
    for (int j = 0; j < s.cells.ny; ++j)
      for (int i = 0; i < s.cells.nx; ++i) {
        const double c[3] = {(i + 0.5) * s.h, (j + 0.5) * s.h, (k + 0.5) * s.h};
        for (const SolidBox& box : s.config.obstacles)
          if (centre_inside(box, c)) {
            s.obstacle_cell.at(i, j, k) = 1;
            if (box.no_slip) s.no_slip_cell.at(i, j, k) = 1;
          }
      }
}

// Solid faces: on the domain boundary, or next to an obstacle cell. Static.
void mark_solid_faces(State& s) {
  for (int a = 0; a < 3; ++a) {
    Field<std::uint8_t>& flags = s.face_flags[a] = Field<std::uint8_t>(face_dims(s.cells, a), kFaceSolid);
    for_each_interior_face(s.cells, a, [&](const int f[3], const int lo[3]) {
      const bool solid = s.obstacle_cell.at(lo[0], lo[1], lo[2]) || s.obstacle_cell.at(f[0], f[1], f[2]);
      flags.at(f[0], f[1], f[2]) = solid ? kFaceSolid : 0;
    });
  }
}

// docs/method.md stage 1: the lattice of spacing d = h / cbrt(N_max), continued
// into a solid from d/2 beyond its face, gives the first fluid cell's centre
// this share of a full cell per solid neighbour along one axis.
double ghost_weight(int particles_per_cell) {
  const double s = std::cbrt(double(particles_per_cell));
  double sum = 0.0;
  for (int m = 0; (m + 0.5) / s < 0.5; ++m) sum += 0.5 - (m + 0.5) / s;
  return sum / s;
}

// Every obstacle cell in the 3x3x3 block around a cell adds k(dx) k(dy) k(dz),
// with k(0) = 1 - 2 kappa and k(+-1) = kappa. Domain walls add nothing of their
// own: the density splat mirrors the particles in them (density.cpp), so a block
// cell beyond a wall is the mirror of the cell inside, an obstacle's ghost
// lattice mirrored too.
void compute_ghost_density(State& s) {
  const double kappa = ghost_weight(s.config.particles_per_cell);
  const double k[3] = {kappa, 1.0 - 2.0 * kappa, kappa};
  const Dims d = s.cells;
  s.ghost_density = Field<float>(d, 0.0f);
  for (int kz = 0; kz < d.nz; ++kz)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        double sum = 0.0;
        for (int c = -1; c <= 1; ++c)
          for (int b = -1; b <= 1; ++b)
            for (int a = -1; a <= 1; ++a) {
              const int n[3] = {i + a, j + b, kz + c};
              int m[3];
              for (int ax = 0; ax < 3; ++ax) m[ax] = std::min(std::max(n[ax], 0), d.extent(ax) - 1);
              if (s.obstacle_cell.at(m[0], m[1], m[2]) != 0) sum += k[a + 1] * k[b + 1] * k[c + 1];
            }
        s.ghost_density.at(i, j, kz) = float(sum);
      }
}

void load_particles(State& s, const float* positions, const float* velocities, std::size_t n) {
  Particles& p = s.particles;
  p.count = n;
  p.position.assign(3 * n, 0.0f);
  p.velocity.assign(3 * n, 0.0f);
  p.id.resize(n);
  for (std::size_t q = 0; q < n; ++q) {
    p.id[q] = static_cast<std::uint32_t>(q);
    for (int a = 0; a < 3; ++a) {
      const float x = positions[3 * q + a], v = velocities[3 * q + a];
      if (!std::isfinite(x) || !std::isfinite(v))
        throw std::invalid_argument("particle " + std::to_string(q) + " has a non-finite position or velocity");
      if (x < 0.0f || double(x) > s.extent[a])
        throw std::invalid_argument("particle " + std::to_string(q) + " lies outside the domain along axis " +
                                    std::to_string(a));
      p.pos(a)[q] = x;
      p.vel(a)[q] = v;
    }
  }
  if (s.config.transfer == Transfer::apic) p.affine.assign(9 * n, 0.0f);
  if (s.config.advection == Advection::rk2) s.grid_velocity_at_particle.assign(3 * n, 0.0f);
}

void configure_sort(State& s) {
  CellSort& sort = s.sort;
  int axis = 2;
  for (int a : {1, 0})
    if (s.cells.extent(a) > s.cells.extent(axis)) axis = a;
  sort.slab_axis = axis;
  int slot = 0;
  for (int a = 0; a < 3; ++a)
    if (a != axis) sort.key_axes[slot++] = a;
  sort.key_axes[2] = axis;
  // A particle in cell c scatters to nodes c-1 .. c+1 along the slab axis. A
  // slab of T cells whose particles may have drifted one cell out of it (the
  // density correction's moves, sort.cpp) reaches nodes sT-2 .. sT+T+1, so
  // T = 4 keeps same-parity slabs apart.
  sort.slab_thickness = 4;
  sort.slab_count = (s.cells.extent(axis) + sort.slab_thickness - 1) / sort.slab_thickness;
  sort.bucket_start.assign(s.cells.size() + 1, 0);
  sort.valid = false;
}

}  // namespace

void initialize_state(State& s, const Config& config, const float* positions, const float* velocities,
                      std::size_t count, int threads) {
  validate(config);
  if (count >= (std::size_t(1) << 31)) throw std::invalid_argument("too many particles (at most 2^31 - 1)");
  s.config = config;
  s.cells = Dims{config.cells[0], config.cells[1], config.cells[2]};
  s.h = config.h;
  s.inv_h = static_cast<float>(1.0 / config.h);
  s.wall_margin = 0.5 * config.h / std::cbrt(double(config.particles_per_cell));  // docs/method.md stage 8
  for (int a = 0; a < 3; ++a) {
    s.extent[a] = config.cells[a] * config.h;
    s.inside_min[a] = float(s.wall_margin);
    s.inside_max[a] = float(s.extent[a] - s.wall_margin);
  }
  s.threads = threads < 1 ? 1 : threads;
  load_particles(s, positions, velocities, count);
  mark_obstacle_cells(s);
  mark_solid_faces(s);
  mark_ghost_faces(s);
  compute_ghost_density(s);
  s.cell_type = Field<std::uint8_t>(s.cells, kAir);
  s.projected_cell_type = Field<std::uint8_t>(s.cells, kAir);
  s.particle_count = Field<std::int32_t>(s.cells, 0);
  s.weight_sum = Field<double>(s.cells, 0.0);
  s.density = Field<float>(s.cells, 0.0f);
  s.pressure = Field<float>(s.cells, 0.0f);
  for (int a = 0; a < 3; ++a) {
    const Dims d = face_dims(s.cells, a);
    s.velocity[a] = Field<float>(d, 0.0f);
    s.accumulator[a].assign(d.size(), FaceAccumulator{0.0, 0.0});
    if (config.transfer == Transfer::flip) {
      s.velocity_old[a] = Field<float>(d, 0.0f);
      s.flip_pairs[a].assign(2 * d.size(), 0.0f);
    }
  }
  if (config.density_correction_on && config.density_correction.mode != DensityMode::off) {
    s.dc = std::make_unique<DensityCorrectionBuffers>();
    s.dc->solve_cell = Field<std::uint8_t>(s.cells, 0);
    s.dc->triggered = Field<std::uint8_t>(s.cells, 0);
    for (Field<std::uint8_t>& f : s.dc->window_scratch) f = Field<std::uint8_t>(s.cells, 0);
    for (int a = 0; a < 3; ++a) s.dc->displacement[a] = Field<float>(face_dims(s.cells, a), 0.0f);
    if (config.density_correction.resample) reserve_resample_buffers(s);
  }
  configure_sort(s);
}
}  // namespace flipcore
