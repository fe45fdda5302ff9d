// No-slip walls: obstacle ghost faces and the viscous ghost count (walls.hpp).
#include "walls.hpp"

#include "internal.hpp"
#include "parallel.hpp"

namespace flipcore {

void tangential_wall_factor_gradient(const State& s, const float x[3], float dw[9]) {
  float ramp[3], slope[3];
  for (int b = 0; b < 3; ++b) {
    ramp[b] = 1.0f;
    slope[b] = 0.0f;
    if (!s.config.no_slip_walls[b]) continue;
    const float g = x[b] * s.inv_h, n = float(s.cells.extent(b));
    ramp[b] = wall_ramp(g, s.cells.extent(b));
    if (ramp[b] < 1.0f) slope[b] = (g < 0.5f * n ? 2.0f : -2.0f) * s.inv_h;
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      float product = b == a ? 0.0f : slope[b];
      for (int c = 0; c < 3; ++c)
        if (c != a && c != b) product *= ramp[c];
      dw[3 * a + b] = product;
    }
}

void mark_ghost_faces(State& s) {
  bool any = false;
  for (const SolidBox& box : s.config.obstacles) any = any || box.no_slip;
  s.has_obstacle_ghosts = any;
  if (!any) return;
  for (int a = 0; a < 3; ++a) {
    Field<std::uint8_t>& ghost = s.ghost_face[a] = Field<std::uint8_t>(face_dims(s.cells, a), 0);
    for_each_interior_face(s.cells, a, [&](const int f[3], const int lo[3]) {
      ghost.at(f[0], f[1], f[2]) = s.no_slip_cell.at(lo[0], lo[1], lo[2]) && s.no_slip_cell.at(f[0], f[1], f[2]);
    });
  }
}

void write_obstacle_ghosts(const State& s, FaceFields& faces) {
  if (!s.has_obstacle_ghosts) return;
  for (int a = 0; a < 3; ++a) {
    Field<float>& u = faces[a];
    const Dims d = u.dims;
    const std::uint8_t* ghost = s.ghost_face[a].data.data();
    const std::uint8_t* flags = s.face_flags[a].data.data();
    // Ghost faces never neighbour each other's sources (those are non-solid),
    // so one in-place pass reads only final values.
    parallel_planes(d.nz, std::size_t(d.nx) * d.ny, s.threads, [&](int k) {
      for (int j = 0; j < d.ny; ++j)
        for (int i = 0; i < d.nx; ++i) {
          const std::size_t f = d.index(i, j, k);
          if (!ghost[f]) continue;
          const int at[3] = {i, j, k};
          double sum = 0.0;
          int count = 0;
          for (int b = 0; b < 3; ++b) {
            if (b == a) continue;
            const std::ptrdiff_t st = d.stride(b);
            if (at[b] > 0 && !(flags[f - st] & kFaceSolid)) { sum += u[f - st]; ++count; }
            if (at[b] + 1 < d.extent(b) && !(flags[f + st] & kFaceSolid)) { sum += u[f + st]; ++count; }
          }
          u[f] = count > 0 ? float(-sum / count) : 0.0f;
        }
    });
  }
}

int ghost_neighbours(const State& s, int a, int i, int j, int k) {
  const Dims d = face_dims(s.cells, a);
  const int at[3] = {i, j, k};
  int count = 0;
  for (int b = 0; b < 3; ++b) {
    if (b == a) continue;
    if (s.config.no_slip_walls[b]) count += (at[b] == 0) + (at[b] + 1 == d.extent(b));
    if (!s.has_obstacle_ghosts) continue;
    const std::size_t f = d.index(i, j, k);
    const std::ptrdiff_t st = d.stride(b);
    if (at[b] > 0 && s.ghost_face[a][f - st]) ++count;
    if (at[b] + 1 < d.extent(b) && s.ghost_face[a][f + st]) ++count;
  }
  return count;
}

}  // namespace flipcore
