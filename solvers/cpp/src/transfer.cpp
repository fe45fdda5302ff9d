// Stages 3 and 7: particle <-> grid transfers (PIC, FLIP, APIC), trilinear
// weights from interpolation.hpp, float64 accumulation.
#include <cstring>

#include "flipcore/stages.hpp"
#include "walls.hpp"
#include "interpolation.hpp"
#include "parallel.hpp"
#include "scatter.hpp"
#include "stencil_batch.hpp"

namespace flipcore {
namespace {

struct AffineOffsets {
  float d0[3], d1[3];  // node minus particle position along each axis, both nodes [m]
};

AffineOffsets affine_offsets(const Stencil& st, int component, const float x[3], double h) {
  AffineOffsets o;
  for (int b = 0; b < 3; ++b) {
    const AxisWeight& w = st.along(component, b);
    const double shift = b == component ? 0.0 : 0.5;
    o.d0[b] = float((w.i0 + shift) * h - x[b]);
    o.d1[b] = float((w.i1 + shift) * h - x[b]);
  }
  return o;
}

// {weight, weighted velocity} as one 2-wide double vector (GCC/Clang vector
// extension: SSE2 on x86-64), so each node costs one multiply and one add.
using WeightPair = double __attribute__((vector_size(16)));

inline void accumulate(FaceAccumulator* slot, WeightPair add) {
  WeightPair sum;
  std::memcpy(&sum, slot, sizeof sum);  // FaceAccumulator is only 8-byte aligned
  sum += add;
  std::memcpy(slot, &sum, sizeof sum);
}

// The two x-neighbour nodes' pairs as one 4-wide vector (AVX2 in the x86-64-v3
// clone, two SSE2 halves otherwise): faces are x-fastest, so when the stencil
// spans two x nodes (dx = 1) their accumulators are adjacent. Only for u, whose
// x axis is the face normal: every particle of a cell then starts at the same x
// node. For v and w (x centred) the particles of one cell start one node apart,
// and a 32-byte load over half of the previous particle's 32-byte store cannot
// take its value from the store buffer: measured slower than the 16-byte path.
using WeightQuad = double __attribute__((vector_size(32)));

inline void accumulate_x_pair(FaceAccumulator* slot, const WeightQuad& add) {
  WeightQuad sum;
  std::memcpy(&sum, slot, sizeof sum);
  sum += add;
  std::memcpy(slot, &sum, sizeof sum);
}

// Adds w_n * {1, v} to the eight nodes of `c`, in corner order (x fastest); the
// weights are the float64 products of corner_weights, so sums are unchanged.
// Each node gets the same product, in the same particle order, on either path
// (the pair path only loads and stores two adjacent nodes at once).
inline void scatter_value(FaceAccumulator* node, const Corners& c, double v, bool x_pairs) {
  const double wx0 = 1.0 - double(c.fx), wx1 = c.fx;
  const double wy[2] = {1.0 - double(c.fy), double(c.fy)}, wz[2] = {1.0 - double(c.fz), double(c.fz)};
  if (x_pairs && c.dx == 1) {
    const WeightQuad value = {1.0, v, 1.0, v}, wx = {wx0, wx0, wx1, wx1};
    for (int z = 0; z < 2; ++z)
      for (int y = 0; y < 2; ++y) {
        const double wyz = wy[y] * wz[z];
        accumulate_x_pair(node + (y ? c.dy : 0) + (z ? c.dz : 0), (wx * wyz) * value);
      }
    return;
  }
  // v and w, and u where both x corners clamp to one node (dx = 0): node by node.
  const WeightPair value = {1.0, v};
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y) {
      const double wyz = wy[y] * wz[z];
      FaceAccumulator* row = node + (y ? c.dy : 0) + (z ? c.dz : 0);
      accumulate(row, (wx0 * wyz) * value);
      accumulate(row + c.dx, (wx1 * wyz) * value);
    }
}

// PIC/FLIP: the particles [begin, begin + count) of one tile range, their
// stencils computed as a batch; each accumulator receives them in order.
FLIPBENCH_KERNEL void scatter_batch(State& s, std::size_t begin, int count) {
  const Particles& p = s.particles;
  const float* const axis[3] = {p.pos(0), p.pos(1), p.pos(2)};
  alignas(32) float x[3][kBatch];
  load_batch(axis, begin, count, x);
  StencilBatch st;
  make_stencil_batch(x, s.inv_h, s.cells, st);
  #pragma GCC unroll 3  // the component selects its stencil axes: resolve it at compile time
  for (int a = 0; a < 3; ++a) {
    CornerBatch c;
    corner_batch(s.velocity[a].dims, st, a, c);
    FaceAccumulator* acc = s.accumulator[a].data();
    const float* v = p.vel(a) + begin;
    for (int q = 0; q < count; ++q) {
      const Corners corner = c.at(q);
      scatter_value(acc + corner.base, corner, v[q], a == 0);  // loop-invariant (folded where the loop unrolls)
    }
  }
}

// APIC: one particle, with its affine term at each node.
void scatter_particle_apic(State& s, std::size_t q) {
  const Particles& p = s.particles;
  const float x[3] = {p.pos(0)[q], p.pos(1)[q], p.pos(2)[q]};
  const Stencil st = make_stencil(x, s.inv_h, s.cells);
  for (int a = 0; a < 3; ++a) {
    const Corners c = corners(s.velocity[a].dims, st.along(a, 0), st.along(a, 1), st.along(a, 2));
    FaceAccumulator* node = s.accumulator[a].data() + c.base;
    const double v = p.vel(a)[q];
    double w[8];
    std::size_t offset[8];
    corner_weights(c, w);
    corner_offsets(c, offset);
    const AffineOffsets o = affine_offsets(st, a, x, s.h);
    const float ca[3] = {p.c(a, 0)[q], p.c(a, 1)[q], p.c(a, 2)[q]};
    for (int n = 0; n < 8; ++n) {
      const double dx = (n & 1) ? o.d1[0] : o.d0[0];
      const double dy = ((n >> 1) & 1) ? o.d1[1] : o.d0[1];
      const double dz = (n >> 2) ? o.d1[2] : o.d0[2];
      const double value = v + ca[0] * dx + ca[1] * dy + ca[2] * dz;
      FaceAccumulator& slot = node[offset[n]];
      slot.weight += w[n];
      slot.weighted_velocity += w[n] * value;
    }
  }
}

// Inside the P2G region, after the scatter: u = sum w v / sum w (0 where no
// weight), the FLIP copy u_old = u, then solid faces zeroed, in one pass.
void finish_faces_in_team(State& s) {
  const bool flip = s.config.transfer == Transfer::flip;
  for (int a = 0; a < 3; ++a) {
    const FaceAccumulator* acc = s.accumulator[a].data();
    const std::uint8_t* flags = s.face_flags[a].data.data();
    float* u = s.velocity[a].data.data();
    float* old = s.velocity_old[a].data.data();
    team_for_nowait(s.velocity[a].size(), [&](std::size_t f) {
      const float value = acc[f].weight > 0.0 ? float(acc[f].weighted_velocity / acc[f].weight) : 0.0f;
      if (flip) old[f] = value;
      u[f] = (flags[f] & kFaceSolid) ? 0.0f : value;
    });
  }
}

}  // namespace

void particles_to_grid(State& s) {
  if (!s.sort.valid) sort_particles_by_cell(s);
  const bool apic = s.config.transfer == Transfer::apic;
  // One region: zero the accumulators, scatter colour by colour, finish the faces.
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (scatter_in_parallel(s))
  {
    for (auto& acc : s.accumulator)
      team_for_nowait(acc.size(), [&](std::size_t f) { acc[f] = FaceAccumulator{0.0, 0.0}; });
    team.wait();
    scatter_tiles(s, team, [&](std::size_t begin, std::size_t end) {
      if (apic) {
        for (std::size_t q = begin; q < end; ++q) scatter_particle_apic(s, q);
      } else {
        for_each_batch(begin, end, [&](std::size_t first, int count) { scatter_batch(s, first, count); });
      }
    });
    // docs/method.md zeroes solid faces at the start of the pressure stage; doing it
    // here (after the FLIP copy) is the same, since forces and viscosity never touch
    // solid faces, and it also holds when the case has no pressure effect.
    finish_faces_in_team(s);
  }
}

namespace {

// FLIP's v = r (v + I(u - u_old)) + (1 - r) I(u) equals r v + I(u - r u_old):
// one interpolation of a blended grid instead of two. It is stored next to u so
// that G2P interpolates I(u) (the PIC value, rk2's first stage) and the blend
// together.
// Inside the G2P region.
void pair_flip_grid_in_team(State& s, float r, StageTeam& team) {
  for (int a = 0; a < 3; ++a) {
    const float* u = s.velocity[a].data.data();
    const float* old = s.velocity_old[a].data.data();
    float* pair = s.flip_pairs[a].data();
    team_for_nowait(s.velocity[a].size(), [&](std::size_t f) {
      pair[2 * f] = u[f];
      pair[2 * f + 1] = u[f] - r * old[f];
    });
  }
  team.wait();
}

// Two floats per lane pair (GCC/Clang vector extension; SSE on x86-64): the
// same float operations as the scalar interpolation, on both values at once.
using FloatPair = float __attribute__((vector_size(8)));

inline FloatPair load_pair(const float* pairs, std::size_t node) {
  FloatPair v;
  std::memcpy(&v, pairs + 2 * node, sizeof v);
  return v;
}

inline FloatPair lerp_pair(FloatPair a, FloatPair b, float f) { return a + f * (b - a); }

// {I(u), I(blend)} at one sample, nested lerps in the order of interpolate().
inline FloatPair interpolate_pair(const float* pairs, const Corners& c) {
  const std::size_t b = c.base;
  const FloatPair c00 = lerp_pair(load_pair(pairs, b), load_pair(pairs, b + c.dx), c.fx);
  const FloatPair c10 = lerp_pair(load_pair(pairs, b + c.dy), load_pair(pairs, b + c.dx + c.dy), c.fx);
  const FloatPair c01 = lerp_pair(load_pair(pairs, b + c.dz), load_pair(pairs, b + c.dx + c.dz), c.fx);
  const FloatPair c11 =
      lerp_pair(load_pair(pairs, b + c.dy + c.dz), load_pair(pairs, b + c.dx + c.dy + c.dz), c.fx);
  return lerp_pair(lerp_pair(c00, c10, c.fy), lerp_pair(c01, c11, c.fy), c.fz);
}

// FLIP G2P of the particles [begin, begin + count).
FLIPBENCH_KERNEL void g2p_flip_batch(State& s, float* sampled, float r, bool walls, std::size_t begin,
                                     int count) {
  Particles& p = s.particles;
  const float* const axis[3] = {p.pos(0), p.pos(1), p.pos(2)};
  alignas(32) float x[3][kBatch];
  load_batch(axis, begin, count, x);
  StencilBatch st;
  make_stencil_batch(x, s.inv_h, s.cells, st);
  // No-slip domain walls (walls.hpp); 1 leaves free slip exact.
  float w[kBatch][3];
  for (int q = 0; q < count; ++q) {
    w[q][0] = w[q][1] = w[q][2] = 1.0f;
    if (walls) {
      const float xq[3] = {x[0][q], x[1][q], x[2][q]};
      tangential_wall_factors(s, xq, w[q]);
    }
  }
  #pragma GCC unroll 3  // the component selects its stencil axes: resolve it at compile time
  for (int a = 0; a < 3; ++a) {
    CornerBatch c;
    corner_batch(s.velocity[a].dims, st, a, c);
    const float* pairs = s.flip_pairs[a].data();
    float* v = p.vel(a) + begin;
    for (int q = 0; q < count; ++q) {
      const FloatPair both = interpolate_pair(pairs, c.at(q)) * w[q][a];
      if (sampled) sampled[a * p.count + begin + std::size_t(q)] = both[0];
      v[q] = r * v[q] + both[1];
    }
  }
}

// One region: the blended grid, then the particles in batches.
void grid_to_particles_flip(State& s, float* sampled) {
  const std::size_t n = s.particles.count;
  const float r = float(s.config.flip_ratio);
  const bool walls = has_no_slip_walls(s.config);
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (worth_a_region(s.threads, n))
  {
    pair_flip_grid_in_team(s, r, team);
    team_for_nowait((n + kBatch - 1) / kBatch, [&](std::size_t b) {
      const std::size_t begin = b * kBatch;
      g2p_flip_batch(s, sampled, r, walls, begin, int(std::min<std::size_t>(kBatch, n - begin)));
    });
  }
}

}  // namespace

void grid_to_particles(State& s) {
  Particles& p = s.particles;
  const Transfer scheme = s.config.transfer;
  float* sampled = s.grid_velocity_at_particle.empty() ? nullptr : s.grid_velocity_at_particle.data();
  s.grid_velocity_at_particle_valid = sampled != nullptr;
  if (scheme == Transfer::flip) {
    grid_to_particles_flip(s, sampled);
    return;
  }
  const bool walls = has_no_slip_walls(s.config);
  parallel_for(p.count, s.threads, [&](std::size_t q) {
    const float x[3] = {p.pos(0)[q], p.pos(1)[q], p.pos(2)[q]};
    const Stencil st = make_stencil(x, s.inv_h, s.cells);
    float w[3] = {1.0f, 1.0f, 1.0f}, dw[9] = {};  // no-slip domain walls (walls.hpp)
    if (walls) {
      tangential_wall_factors(s, x, w);
      if (scheme == Transfer::apic) tangential_wall_factor_gradient(s, x, dw);
    }
    for (int a = 0; a < 3; ++a) {
      const Corners c = corners(s.velocity[a].dims, st.along(a, 0), st.along(a, 1), st.along(a, 2));
      const CornerValues nodes = load_corners(s.velocity[a].data.data(), c);
      const float free_slip = interpolate(nodes, c);
      const float pic = free_slip * w[a];
      if (sampled) sampled[a * p.count + q] = pic;
      p.vel(a)[q] = pic;
      if (scheme == Transfer::apic) {
        float grad[3];
        interpolant_gradient(nodes, c, s.inv_h, grad);
        // The gradient of w I(u): w grad I(u) + I(u) grad w (both 1 and 0 without walls).
        for (int b = 0; b < 3; ++b) p.c(a, b)[q] = grad[b] * w[a] + free_slip * dw[3 * a + b];
      }
    }
  });
}
}  // namespace flipcore
