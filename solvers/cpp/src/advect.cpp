// Stage 8: move particles (euler with the particle velocity, or rk2 midpoint
// through the grid), then keep them inside the domain and out of obstacles.
#include <cmath>

#include "flipcore/stages.hpp"
#include "interpolation.hpp"
#include "parallel.hpp"
#include "stencil_batch.hpp"
#include "walls.hpp"

namespace flipcore {
namespace {

constexpr int kObstaclePasses = 3;  // enough for touching boxes (docs/method.md)

// The grid velocity at the first `count` points of a batch. Inlined into
// advect_batch, so that its AVX2 clone (dispatch.hpp) compiles the sampling too.
[[gnu::always_inline]] inline void sample_grid_velocity(const State& s, const float (&x)[3][kBatch], int count,
                                                        float (&out)[3][kBatch]) {
  sample_faces(s.velocity, s.inv_h, s.cells, x, out);
  if (!has_no_slip_walls(s.config)) return;
  for (int q = 0; q < count; ++q) {  // no-slip domain walls (walls.hpp)
    const float xq[3] = {x[0][q], x[1][q], x[2][q]};
    float w[3];
    tangential_wall_factors(s, xq, w);
    for (int a = 0; a < 3; ++a) out[a][q] *= w[a];
  }
}

// Inside the obstacle box grown by `grow` on every side (open box, so a particle
// pushed onto its face is outside).
bool inside_grown_box(const SolidBox& box, const float x[3], double grow) {
  for (int a = 0; a < 3; ++a)
    if (!(box.min[a] - grow < x[a] && x[a] < box.max[a] + grow)) return false;
  return true;
}

// The float nearest `target` on the far side of it (below or above), so the
// pushed particle really lies outside the grown box.
float float_below(double target) {
  const float f = float(target);
  return double(f) > target ? std::nextafter(f, -INFINITY) : f;
}
float float_above(double target) {
  const float f = float(target);
  return double(f) < target ? std::nextafter(f, INFINITY) : f;
}

// Pushes x out of `box` grown by `m` through its nearest face whose target stays
// at least m inside the domain (a face on or near a wall would push the
// particle out of the domain; docs/method.md). Returns the axis or -1.
int push_out_of_box(const SolidBox& box, float x[3], double m, const std::array<double, 3>& extent) {
  double best = INFINITY;
  int axis = -1;
  float target = 0.0f;
  for (int a = 0; a < 3; ++a) {
    const double below = box.min[a] - m, above = box.max[a] + m;
    if (below >= m && x[a] - below < best) { best = x[a] - below; axis = a; target = float_below(below); }
    if (above <= extent[a] - m && above - x[a] < best) { best = above - x[a]; axis = a; target = float_above(above); }
  }
  if (axis >= 0) x[axis] = target;
  return axis;
}

}  // namespace

void push_out_of_obstacles(const State& s, float x[3], float v[3]) {
  const double m = s.wall_margin;
  for (int pass = 0; pass < kObstaclePasses; ++pass) {
    bool moved = false;
    for (const SolidBox& box : s.config.obstacles) {
      if (!inside_grown_box(box, x, m)) continue;
      const int axis = push_out_of_box(box, x, m, s.extent);
      if (axis < 0) continue;
      if (v) v[axis] = 0.0f;
      moved = true;
    }
    if (!moved) break;
  }
}

namespace {

// Moves the particles [begin, begin + count); first_stage: rk2's first-stage
// velocities, or null.
FLIPBENCH_KERNEL void advect_batch(State& s, const float* first_stage, std::size_t begin, int count) {
  Particles& p = s.particles;
  const float dt = float(s.dt);
  const float* const position[3] = {p.pos(0), p.pos(1), p.pos(2)};
  const float* const velocity[3] = {p.vel(0), p.vel(1), p.vel(2)};
  alignas(32) float x[3][kBatch], v[3][kBatch];
  load_batch(position, begin, count, x);
  load_batch(velocity, begin, count, v);
  if (s.config.advection == Advection::rk2) {
    // Sampling writes only the first `count` lanes, but the loops below run over
    // all kBatch: zeroed tails keep mid (and the stencils built from it) on the
    // tail's copy of the first particle instead of reading indeterminate floats.
    alignas(32) float v1[3][kBatch] = {}, mid[3][kBatch], v2[3][kBatch] = {};
    if (first_stage) {
      const float* const sampled[3] = {first_stage, first_stage + p.count, first_stage + 2 * p.count};
      load_batch(sampled, begin, count, v1);
    } else {
      sample_grid_velocity(s, x, count, v1);
    }
    for (int a = 0; a < 3; ++a)
      for (int q = 0; q < kBatch; ++q) mid[a][q] = x[a][q] + 0.5f * dt * v1[a][q];
    sample_grid_velocity(s, mid, count, v2);
    for (int a = 0; a < 3; ++a)
      for (int q = 0; q < kBatch; ++q) x[a][q] += dt * v2[a][q];
  } else {
    for (int a = 0; a < 3; ++a)
      for (int q = 0; q < kBatch; ++q) x[a][q] += dt * v[a][q];
  }
  for (int q = 0; q < count; ++q) {
    float xq[3] = {x[0][q], x[1][q], x[2][q]}, vq[3] = {v[0][q], v[1][q], v[2][q]};
    keep_particle_inside(s, xq, vq);
    for (int a = 0; a < 3; ++a) {
      p.pos(a)[begin + std::size_t(q)] = xq[a];
      p.vel(a)[begin + std::size_t(q)] = vq[a];
    }
  }
}

}  // namespace

void advect_particles(State& s) {
  const std::size_t n = s.particles.count;
  const float* first_stage = s.grid_velocity_at_particle_valid ? s.grid_velocity_at_particle.data() : nullptr;
  parallel_for((n + kBatch - 1) / kBatch, s.threads, [&](std::size_t b) {
    const std::size_t begin = b * kBatch;
    advect_batch(s, first_stage, begin, int(std::min<std::size_t>(kBatch, n - begin)));
  }, kMinParallelItems / kBatch);
  s.sort.valid = false;
  s.grid_velocity_at_particle_valid = false;
}

}  // namespace flipcore
