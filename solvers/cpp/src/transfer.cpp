// Stages 3 and 7: particle <-> grid transfers (PIC, FLIP, APIC), trilinear
// weights from interpolation.hpp, float64 accumulation.
#include <cstring>

#include "flipcore/stages.hpp"
#include "interpolation.hpp"
#include "parallel.hpp"
#include "scatter.hpp"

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

void scatter_particle(State& s, std::size_t q, bool apic) {
  const Particles& p = s.particles;
  const float x[3] = {p.pos(0)[q], p.pos(1)[q], p.pos(2)[q]};
  const Stencil st = make_stencil(x, s.inv_h, s.cells);
  for (int a = 0; a < 3; ++a) {
    const Corners c = corners(s.velocity[a].dims, st.along(a, 0), st.along(a, 1), st.along(a, 2));
    double w[8];
    std::size_t offset[8];
    corner_weights(c, w);
    corner_offsets(c, offset);
    FaceAccumulator* node = s.accumulator[a].data() + c.base;
    const double v = p.vel(a)[q];
    if (!apic) {
      for (int n = 0; n < 8; ++n) {
        FaceAccumulator& slot = node[offset[n]];
        slot.weight += w[n];
        slot.weighted_velocity += w[n] * v;
      }
      continue;
    }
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

void normalize_faces(State& s) {
  for (int a = 0; a < 3; ++a) {
    const FaceAccumulator* acc = s.accumulator[a].data();
    float* u = s.velocity[a].data.data();
    parallel_for(s.velocity[a].size(), s.threads, [&](std::size_t f) {
      u[f] = acc[f].weight > 0.0 ? float(acc[f].weighted_velocity / acc[f].weight) : 0.0f;
    });
  }
}

void zero_solid_faces(State& s) {
  for (int a = 0; a < 3; ++a) {
    const std::uint8_t* flags = s.face_flags[a].data.data();
    float* u = s.velocity[a].data.data();
    parallel_for(s.velocity[a].size(), s.threads, [&](std::size_t f) {
      if (flags[f] & kFaceSolid) u[f] = 0.0f;
    });
  }
}

}  // namespace

void particles_to_grid(State& s) {
  if (!s.sort.valid) sort_particles_by_cell(s);
  for (auto& acc : s.accumulator) std::memset(acc.data(), 0, acc.size() * sizeof(FaceAccumulator));
  const bool apic = s.config.transfer == Transfer::apic;
  for_each_slab_colored(s, [&](std::size_t begin, std::size_t end) {
    for (std::size_t q = begin; q < end; ++q) scatter_particle(s, q, apic);
  });
  normalize_faces(s);
  if (s.config.transfer == Transfer::flip)
    for (int a = 0; a < 3; ++a) s.velocity_old[a].data = s.velocity[a].data;
  // docs/method.md zeroes solid faces at the start of the pressure stage; doing it
  // here (after the FLIP copy) is the same, since forces and viscosity never touch
  // solid faces, and it also holds when the case has no pressure effect.
  zero_solid_faces(s);
}

// FLIP's v = r (v + I(u - u_old)) + (1 - r) I(u) equals r v + I(u - r u_old):
// one interpolation of a blended grid instead of two.
void blend_flip_grid(State& s, float r) {
  for (int a = 0; a < 3; ++a) {
    const float* u = s.velocity[a].data.data();
    const float* old = s.velocity_old[a].data.data();
    float* blend = s.flip_blend[a].data.data();
    parallel_for(s.velocity[a].size(), s.threads, [&](std::size_t f) { blend[f] = u[f] - r * old[f]; });
  }
}

void grid_to_particles(State& s) {
  Particles& p = s.particles;
  const Transfer scheme = s.config.transfer;
  const float r = float(s.config.flip_ratio);
  if (scheme == Transfer::flip) blend_flip_grid(s, r);
  float* sampled = s.grid_velocity_at_particle.empty() ? nullptr : s.grid_velocity_at_particle.data();
  parallel_for(p.count, s.threads, [&](std::size_t q) {
    const float x[3] = {p.pos(0)[q], p.pos(1)[q], p.pos(2)[q]};
    const Stencil st = make_stencil(x, s.inv_h, s.cells);
    for (int a = 0; a < 3; ++a) {
      const Corners c = corners(s.velocity[a].dims, st.along(a, 0), st.along(a, 1), st.along(a, 2));
      const CornerValues nodes = load_corners(s.velocity[a].data.data(), c);
      const float pic = interpolate(nodes, c);
      if (sampled) sampled[a * p.count + q] = pic;
      float& v = p.vel(a)[q];
      if (scheme == Transfer::pic) {
        v = pic;
      } else if (scheme == Transfer::flip) {
        v = r * v + gather(s.flip_blend[a].data.data(), c);
      } else {
        v = pic;
        float grad[3];
        interpolant_gradient(nodes, c, s.inv_h, grad);
        for (int b = 0; b < 3; ++b) p.c(a, b)[q] = grad[b];
      }
    }
  });
  s.grid_velocity_at_particle_valid = sampled != nullptr;
}

void apply_gravity(State& s) {
  for (int a = 0; a < 3; ++a) {
    const float dv = float(s.config.gravity[a] * s.dt);
    if (dv == 0.0f) continue;
    const std::uint8_t* flags = s.face_flags[a].data.data();
    float* u = s.velocity[a].data.data();
    parallel_for(s.velocity[a].size(), s.threads, [&](std::size_t f) {
      if (flags[f] & kFaceFluidAdjacent) u[f] += dv;
    });
  }
}

}  // namespace flipcore
