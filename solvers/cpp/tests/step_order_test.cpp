// The step ends with the density correction, as the IDP authors' loop does
// (docs/method.md, "Stages"): stages 3-8 on the estimate the previous step
// ended with, then stage 1 on the moved particles and stage 2.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

// A resting 8-per-cell lattice six cells deep in 10^3 cells (h = 1 cm), no
// pressure and no gravity, PIC and Euler advection: the particles move as told.
// The 3^3-cell block around the centre of cell (4, 2, 4) converges on it at
// `rate` [1/s], which packs that cell to ~1.22 in one 0.01 s step.
testing::Scene converging_pool(bool correct, double rate = 10.0) {
  testing::Scene s = testing::make_scene(10, 10, 10, 0.01);
  s.config.gravity_on = false;
  s.config.pressure_on = false;
  s.config.transfer = Transfer::pic;
  s.config.advection = Advection::euler;
  s.config.dt_max = 0.01;
  s.config.density_correction_on = correct;
  s.config.density_correction.mode = DensityMode::always;
  const double h = s.config.h, centre[3] = {4.5, 2.5, 4.5};
  for (int k = 0; k < 20; ++k)
    for (int j = 0; j < 12; ++j)
      for (int i = 0; i < 20; ++i) {
        const double x[3] = {(i + 0.5) / 2, (j + 0.5) / 2, (k + 0.5) / 2};  // in cells
        bool inside = true;
        for (int a = 0; a < 3; ++a) inside = inside && std::abs(x[a] - centre[a]) < 1.5;
        for (int a = 0; a < 3; ++a) {
          s.positions.push_back(float(x[a] * h));
          s.velocities.push_back(inside ? float(-rate * (x[a] - centre[a]) * h) : 0.0f);
        }
      }
  return s;
}

// rho/rho0 of cell (4, 2, 4) as stage 1 estimates the solver's current positions.
float packed_cell_now(const Solver& solver) {
  const Particles& p = solver.state().particles;
  const testing::Scene probe = converging_pool(false);
  std::vector<float> x(3 * p.count), v(3 * p.count, 0.0f);
  for (std::size_t q = 0; q < p.count; ++q)
    for (int a = 0; a < 3; ++a) x[3 * q + a] = p.pos(a)[q];
  const Solver fresh(probe.config, x.data(), v.data(), p.count);  // its constructor runs stage 1
  return fresh.state().density.at(4, 2, 4);
}

TEST(StepOrder, AStepReturnsTheStateItsOwnCorrectionLeft) {
  Solver off = converging_pool(false).solver();
  EXPECT_NEAR(off.state().density.at(4, 2, 4), 1.0f, 1e-5f);  // nothing to correct at the start
  off.step();
  const float moved = packed_cell_now(off);
  ASSERT_GT(moved, 1.15f);  // the excess is the step's own motion
  Solver on = converging_pool(true).solver();
  const StepStats& st = on.step();
  EXPECT_TRUE(st.dc_triggered);
  EXPECT_GT(st.dc_iterations, 0);
  // Corrected at the step's end: with the correction first (the order before)
  // the lattice had nothing to correct and the cell read `moved`.
  EXPECT_LT(packed_cell_now(on) - 1.0f, 0.5f * (moved - 1.0f));
  // The density the step leaves is its closing stage 1's, before the correction moved the particles.
  EXPECT_NEAR(on.state().density.at(4, 2, 4), moved, 1e-5f);
}

// The order before, from the stage functions: stage 1, dt, then stages 3-8.
void step_correction_first(State& s) {
  density_estimate_stage(s);
  const StepSize size = choose_time_step(s, -1.0);
  s.dt = size.dt;
  particles_to_grid(s);
  if (s.config.gravity_on) apply_gravity(s);
  if (s.config.viscosity_on) apply_viscosity(s);
  if (s.config.pressure_on) project_pressure(s);
  extrapolate_velocity(s);
  grid_to_particles(s);
  advect_particles(s);
  s.time = size.capped ? size.land_on : s.time + size.dt;
  s.step += 1;
}

// Positions and velocities by particle id, the faces and the pressure.
std::vector<float> outcome(const State& s) {
  const Particles& p = s.particles;
  std::vector<float> out(6 * p.count);
  for (std::size_t q = 0; q < p.count; ++q)
    for (int a = 0; a < 3; ++a) {
      out[6 * p.id[q] + a] = p.pos(a)[q];
      out[6 * p.id[q] + 3 + a] = p.vel(a)[q];
    }
  for (const Field<float>& f : s.velocity) out.insert(out.end(), f.data.begin(), f.data.end());
  out.insert(out.end(), s.pressure.data.begin(), s.pressure.data.end());
  return out;
}

// Without the correction a step does what it did before, bit for bit at every
// step: stage 1 at the end of step n sees the positions stage 1 at the start of
// step n + 1 saw. A dam column with an obstacle, no-slip walls and viscosity, on two threads.
TEST(StepOrder, WithoutTheCorrectionAStepIsTheStepOfTheOrderBefore) {
  for (Transfer transfer : {Transfer::flip, Transfer::apic}) {
    testing::Scene scene = testing::make_scene(16, 12, 4, 0.01);
    scene.config.transfer = transfer;
    scene.config.no_slip_walls = {true, true, true};
    scene.config.viscosity_on = true;
    scene.config.viscosity = 1e-3;
    scene.config.obstacles.push_back({{0.1, 0.0, 0.0}, {0.12, 0.03, 0.04}, true});
    testing::add_box(scene, {0.0, 0.0, 0.0}, {0.06, 0.1, 0.04}, 1.0, {0.3, 0.0, 0.0});
    Solver solver = scene.solver(2);
    State before;
    initialize_state(before, scene.config, scene.positions.data(), scene.velocities.data(), scene.count(), 2);
    for (int n = 1; n <= 12; ++n) {
      const double dt = solver.step().dt;
      step_correction_first(before);
      ASSERT_EQ(dt, before.dt) << "step " << n;
      ASSERT_EQ(outcome(solver.state()), outcome(before)) << "step " << n;
    }
  }
}

}  // namespace
}  // namespace flipcore
