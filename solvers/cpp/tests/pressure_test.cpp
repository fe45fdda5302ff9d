#include <gtest/gtest.h>

#include <cmath>

#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "poisson.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

double rms_fluid_divergence(const State& s) {
  double sum = 0.0;
  long n = 0;
  const Dims d = s.cells;
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        if (s.cell_type[d.index(i, j, k)] != kFluid) continue;
        double out = 0.0;
        for (int a = 0; a < 3; ++a) {
          int up[3] = {i, j, k};
          up[a] += 1;
          out += double(s.velocity[a].at(up[0], up[1], up[2])) - s.velocity[a].at(i, j, k);
        }
        sum += (out / s.h) * (out / s.h);
        ++n;
      }
  return std::sqrt(sum / std::max(1L, n));
}

void expect_divergence_free(Preconditioner preconditioner) {
  testing::Scene s = testing::make_scene(16, 16, 8, 0.05);
  s.config.pressure.tolerance = 1e-6;
  s.config.pressure.preconditioner = preconditioner;
  s.config.obstacles.push_back({{0.4, 0.0, 0.0}, {0.5, 0.2, 0.4}});
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.35, 0.6, 0.4}, 1.0, {1.0, -0.5, 0.25});
  testing::add_box(s, {0.55, 0.05, 0.05}, {0.75, 0.3, 0.3}, 1.0, {-2.0, 0.0, 0.5}, 7);
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::p2g);
  solver.run_stage(Stage::forces);
  const double before = rms_fluid_divergence(solver.state());
  solver.run_stage(Stage::pressure);
  const State& st = solver.state();
  ASSERT_GT(before, 1.0);
  EXPECT_LE(st.stats.pressure_residual, s.config.pressure.tolerance);
  EXPECT_GT(st.stats.pressure_iterations, 0);
  // ||div after|| / ||div before|| is the relative CG residual, plus float32
  // rounding of the face velocities (~1e-7 relative per face).
  EXPECT_LE(rms_fluid_divergence(st), s.config.pressure.tolerance * before + 1e-6 * 2.0 / s.config.h);
}

TEST(Pressure, ProjectionLeavesFluidCellsDivergenceFreeMic0) { expect_divergence_free(Preconditioner::mic0); }
TEST(Pressure, ProjectionLeavesFluidCellsDivergenceFreeIc0) { expect_divergence_free(Preconditioner::ic0); }
TEST(Pressure, ProjectionLeavesFluidCellsDivergenceFreeUnpreconditioned) {
  expect_divergence_free(Preconditioner::none);
}

// The pressure solve starts from the previous step's pressure, scaled to its
// best multiple in the A-norm: re-solving the same system from its own
// solution (here doubled, which the scaling undoes) takes a fraction of the
// iterations of the zero start, to the same tolerance; switched off, it
// repeats the zero start exactly.
int resolve_iterations(bool warm, float guess_scale, int* first_iterations) {
  testing::Scene s = testing::make_scene(16, 16, 8, 0.05);
  s.config.pressure.tolerance = 1e-6;
  s.config.pressure_warm_start = warm;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.35, 0.6, 0.4}, 1.0, {1.0, -0.5, 0.25});
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::p2g);
  solver.run_stage(Stage::forces);
  const FaceFields before = solver.state().velocity;
  solver.run_stage(Stage::pressure);
  *first_iterations = solver.last_stats().pressure_iterations;
  State& st = solver.mutable_state();
  st.velocity = before;
  for (float& p : st.pressure.data) p *= guess_scale;
  solver.run_stage(Stage::pressure);
  EXPECT_LE(st.stats.pressure_residual, s.config.pressure.tolerance);
  return st.stats.pressure_iterations;
}

TEST(Pressure, WarmStartFromTheSolutionNeedsFewIterations) {
  int cold = 0;
  const int warm = resolve_iterations(true, 2.0f, &cold);
  ASSERT_GT(cold, 10);
  EXPECT_LE(warm, cold / 3);
  int first = 0;
  EXPECT_EQ(resolve_iterations(false, 2.0f, &first), cold);
  EXPECT_EQ(first, cold);
}

TEST(Pressure, ZeroRightHandSideGivesZeroPressureInZeroIterations) {
  testing::Scene s = testing::make_scene(6, 6, 6, 0.1);
  s.config.gravity_on = false;
  testing::add_box(s, {0.1, 0.1, 0.1}, {0.5, 0.3, 0.5});
  Solver solver = s.solver();
  solver.step();
  EXPECT_EQ(solver.last_stats().pressure_iterations, 0);
  for (float p : solver.state().pressure.data) EXPECT_EQ(p, 0.0f);
}

TEST(Pressure, SolidFacesCarryZeroVelocityAfterTheStep) {
  testing::Scene s = testing::make_scene(8, 8, 4, 0.1);
  s.config.obstacles.push_back({{0.3, 0.0, 0.0}, {0.5, 0.3, 0.4}});
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.3, 0.6, 0.4}, 1.0, {3.0, 0.0, 1.0});
  Solver solver = s.solver();
  for (int n = 0; n < 5; ++n) solver.step();
  const State& st = solver.state();
  for (int a = 0; a < 3; ++a)
    for (std::size_t f = 0; f < st.velocity[a].size(); ++f) {
      if (st.face_flags[a][f] & kFaceSolid) {
        ASSERT_EQ(st.velocity[a][f], 0.0f);
      }
    }
}

}  // namespace
}  // namespace flipcore

namespace flipcore {
namespace {

// docs/method.md "Closed, completely filled containers": the pinned pure-Neumann
// solve balances gravity, so a full closed box stays still.
TEST(Pressure, ClosedCompletelyFilledContainerStaysStill) {
  testing::Scene s = testing::make_scene(8, 8, 8, 0.01);
  s.config.pressure.tolerance = 1e-8;
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.solve = {1e-4, 200, Preconditioner::mic0};
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.08, 0.08, 0.08});
  Solver solver = s.solver();
  for (int n = 0; n < 40; ++n) solver.step();
  const State& st = solver.state();
  double worst = 0.0;
  for (std::size_t q = 0; q < st.particles.count; ++q)
    for (int a = 0; a < 3; ++a) worst = std::max(worst, std::abs(double(st.particles.vel(a)[q])));
  EXPECT_LT(worst, 1e-3);
  EXPECT_LE(st.stats.pressure_residual, 1e-8);
  long fluid = 0;
  for (std::uint8_t t : st.cell_type.data) fluid += t == kFluid;
  EXPECT_EQ(fluid, 8 * 8 * 8);  // nothing collapsed against a wall
}

// subtract_cell_gradient skips the face rows between cell rows without an
// unknown when given the workspace that solved q: on a field with arbitrary
// values (-0.0 and large ones among them) it gives the bits of the full pass,
// which runs without it.
TEST(Pressure, GradientWithRowsSkippedGivesTheFullPassBits) {
  testing::Scene s = testing::make_scene(16, 12, 10, 0.05);
  testing::add_box(s, {0.1, 0.0, 0.1}, {0.45, 0.3, 0.35}, 1.0, {1.0, -0.5, 0.25});
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::p2g);
  solver.run_stage(Stage::forces);
  solver.run_stage(Stage::pressure);
  State& st = solver.mutable_state();
  const PoissonWorkspace& ws = *st.poisson;
  long empty = 0, filled = 0;
  for (std::size_t r = 0; r + 1 < ws.row_first.size(); ++r) (ws.row_first[r + 1] == ws.row_first[r] ? empty : filled)++;
  ASSERT_GT(empty, 0);
  ASSERT_GT(filled, 0);
  FaceFields skipped = st.velocity;
  std::uint32_t seed = 7u;
  for (Field<float>& f : skipped)
    for (float& u : f.data) {
      seed = seed * 1664525u + 1013904223u;
      u = seed % 5 == 0 ? -0.0f : float(int(seed >> 8) - (1 << 23)) * 1e-3f;
    }
  FaceFields full = skipped;
  const FaceFields before = skipped;
  const double factor = st.dt / st.config.density;
  subtract_cell_gradient(st, ws.x, factor, skipped, &ws);
  subtract_cell_gradient(st, ws.x, factor, full);
  long changed = 0;
  for (int a = 0; a < 3; ++a) {
    ASSERT_EQ(skipped[a].data.size(), full[a].data.size());
    for (std::size_t f = 0; f < full[a].data.size(); ++f) {
      EXPECT_EQ(std::signbit(skipped[a].data[f]), std::signbit(full[a].data[f])) << a << " " << f;
      EXPECT_EQ(skipped[a].data[f], full[a].data[f]) << a << " " << f;
      changed += full[a].data[f] != before[a].data[f];
    }
  }
  EXPECT_GT(changed, 0);
}

}  // namespace
}  // namespace flipcore
