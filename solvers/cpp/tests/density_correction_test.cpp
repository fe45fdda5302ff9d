#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

float max_density(const State& s) { return *std::max_element(s.density.data.begin(), s.density.data.end()); }

void expect_lowers_max_density(DensityScope scope) {
  testing::Scene s = testing::make_scene(12, 12, 12, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
  s.config.density_correction.scope = scope;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.5, 0.5, 0.5}, 4.0);
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  const float before = max_density(solver.state());
  ASSERT_GT(before, 3.0f);
  solver.run_stage(Stage::density_correction);
  EXPECT_TRUE(solver.state().stats.dc_triggered);
  EXPECT_GT(solver.state().stats.dc_solve_cells, 0);
  solver.run_stage(Stage::density_estimate);
  const float after = max_density(solver.state());
  EXPECT_LT(after, before - 0.5f) << "before " << before << " after " << after;
  EXPECT_EQ(solver.state().particles.count, s.count());
}

TEST(DensityCorrection, LowersMaxDensityOfOverpackedBlobGlobal) { expect_lowers_max_density(DensityScope::global); }
TEST(DensityCorrection, LowersMaxDensityOfOverpackedBlobLocal) { expect_lowers_max_density(DensityScope::local); }

TEST(DensityCorrection, LocalScopeSolvesOnlyTheWindowAroundTheBlob) {
  testing::Scene s = testing::make_scene(16, 8, 8, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.scope = DensityScope::local;
  s.config.density_correction.margin = 1;
  s.config.density_correction.alpha = 2.0;  // the jittered calm layer stays below
  testing::add_box(s, {0.0, 0.0, 0.0}, {1.6, 0.2, 0.8});       // a calm layer
  testing::add_box(s, {0.0, 0.4, 0.0}, {0.2, 0.6, 0.2}, 4.0, {0, 0, 0}, 3);  // a packed blob above it
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::density_correction);
  const State& st = solver.state();
  long fluid = 0;
  for (std::uint8_t t : st.cell_type.data) fluid += t == kFluid;
  EXPECT_TRUE(st.stats.dc_triggered);
  EXPECT_GT(st.stats.dc_solve_cells, 0);
  EXPECT_LT(st.stats.dc_solve_cells, fluid / 2);
}

// Resampled particles take the grid velocity as G2P samples it: within half a
// cell of a no-slip wall the tangential components carry the wall's ramp, and
// APIC's c_p its gradient (walls.hpp). Before, they took the free-slip sample.
TEST(DensityCorrection, ResampledVelocitiesCarryTheNoSlipWallRamp) {
  testing::Scene s = testing::make_scene(10, 10, 10, 0.1);
  s.config.transfer = Transfer::apic;
  s.config.no_slip_walls = {true, true, true};
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
  const double h = s.config.h;
  for (int q = 0; q < 40; ++q)  // stacked on the centre of floor cell (4, 0, 4)
    for (double x : {4.5 * h, 0.5 * h, 4.5 * h}) {
      s.positions.push_back(float(x));
      s.velocities.push_back(0.0f);
    }
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);  // sorts the particles by cell
  State& st = solver.mutable_state();
  ASSERT_GT(double(st.density.at(4, 0, 4)), s.config.density_correction.resample_above);
  std::fill(st.dc->solve_cell.data.begin(), st.dc->solve_cell.data.end(), std::uint8_t{0});
  st.dc->solve_cell.at(4, 0, 4) = 1;
  std::fill(st.velocity[0].data.begin(), st.velocity[0].data.end(), 1.0f);  // u = 1 m/s everywhere
  for (int a : {1, 2}) std::fill(st.velocity[a].data.begin(), st.velocity[a].data.end(), 0.0f);
  ASSERT_EQ(resample_degenerate_cells(st), 1);
  const Particles& p = st.particles;
  int near_floor = 0;
  for (std::size_t q = 0; q < p.count; ++q) {
    const double y = p.pos(1)[q] / h, z = p.pos(2)[q] / h;
    ASSERT_GT(z, 3.0);  // far from the z walls: only the floor's ramp applies
    const double ramp = std::min(1.0, 2.0 * y);
    near_floor += ramp < 1.0;
    EXPECT_NEAR(p.vel(0)[q], ramp, 1e-6) << "y/h = " << y;
    EXPECT_EQ(p.vel(1)[q], 0.0f);
    EXPECT_EQ(p.vel(2)[q], 0.0f);
    EXPECT_NEAR(p.c(0, 1)[q], ramp < 1.0 ? 2.0 / h : 0.0, 1e-4) << "y/h = " << y;  // d(u ramp)/dy
    EXPECT_EQ(p.c(0, 0)[q], 0.0f);
  }
  EXPECT_GT(near_floor, 0);  // some particles were re-placed within half a cell of the floor
}

TEST(DensityCorrection, VelocitiesAreNotChanged) {
  testing::Scene s = testing::make_scene(8, 8, 8, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
  s.config.density_correction.resample = false;  // resampled particles take the grid velocity
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.4, 0.4, 0.4}, 4.0, {0.5, 0.25, -0.125});
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::density_correction);
  const Particles& p = solver.state().particles;
  for (std::size_t q = 0; q < p.count; ++q) {
    ASSERT_EQ(p.vel(0)[q], 0.5f);
    ASSERT_EQ(p.vel(1)[q], 0.25f);
    ASSERT_EQ(p.vel(2)[q], -0.125f);
  }
}

// docs/method.md "Closed, completely filled containers": the density solve's
// right-hand side loses its mean there, so the pinned cell is no sink (it was:
// cell (0, 0, 0) gathered ~115 of 4096 particles in 5 steps) and over-dense
// cells spread into the rest of the box.
TEST(DensityCorrection, InAFullClosedBoxNeverConcentratesParticles) {
  testing::Scene s = testing::make_scene(8, 8, 8, 0.01);
  s.config.particles_per_cell = 8;
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
  s.config.density_correction.solve = {1e-4, 200, Preconditioner::mic0};
  s.config.density_correction.passes = 1;  // one pass per step, so that every step leaves cells to correct
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.08, 0.08, 0.08});
  Solver solver = s.solver();
  solver.step();
  const float first_max = max_density(solver.state());
  ASSERT_GT(first_max, 1.05f);  // the jittered seeding leaves cells to correct
  for (int n = 0; n < 10; ++n) {
    solver.step();
    const State& st = solver.state();
    ASSERT_TRUE(st.stats.dc_triggered);
    EXPECT_EQ(st.stats.dc_solve_cells, 8 * 8 * 8);
    std::vector<int> count(st.cells.size(), 0);
    for (std::size_t q = 0; q < st.particles.count; ++q) {
      int ijk[3];
      for (int a = 0; a < 3; ++a)
        ijk[a] = std::clamp(int(st.particles.pos(a)[q] / st.h), 0, st.cells.extent(a) - 1);
      ++count[st.cells.index(ijk[0], ijk[1], ijk[2])];
    }
    EXPECT_LE(*std::max_element(count.begin(), count.end()), 2 * 8) << "step " << n;
    EXPECT_LE(max_density(st), first_max) << "step " << n;
  }
  EXPECT_LT(max_density(solver.state()), 1.05f);
}

// A resting pool (2 x 2 x 2 lattice per cell, 8 per cell, air above row 6) with
// one cell holding 3 lattice rows along x instead of 2 (rho/rho0 1.23): the
// splat spreads a cell's volume change over its neighbours (own share
// (3/4)^3), so one pass removes only about half of the excess, next to the +x
// wall as inside; three passes bring it below 1.07
// (docs/method.md stage 2, `passes`). Returns the cell's rho/rho0 after stage 2.
float one_cell_excess_after_correction(int cell_x, int passes) {
  constexpr int n = 10;
  testing::Scene s = testing::make_scene(n, n, n, 0.01);
  s.config.particles_per_cell = 8;
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
  s.config.density_correction.passes = passes;
  const double h = s.config.h;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < n; ++i) {
        const bool packed = i == cell_x && j == 2 && k == 5;
        const std::vector<double> rows = packed ? std::vector<double>{1.0 / 6, 0.5, 5.0 / 6} : std::vector<double>{0.25, 0.75};
        for (double a : rows)
          for (double b : {0.25, 0.75})
            for (double c : {0.25, 0.75})
              for (double x : {i + a, j + b, k + c}) {
                s.positions.push_back(float(x * h));
                s.velocities.push_back(0.0f);
              }
      }
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  EXPECT_GT(solver.state().density.at(cell_x, 2, 5), 1.2f);
  solver.run_stage(Stage::density_correction);
  solver.run_stage(Stage::density_estimate);
  return solver.state().density.at(cell_x, 2, 5);
}

TEST(DensityCorrection, OnePassRemovesAboutHalfOfAOneCellExcessNextToAWallAsInside) {
  const float inside = one_cell_excess_after_correction(4, 1), second = one_cell_excess_after_correction(8, 1);
  EXPECT_GT(inside, 1.1f);  // the limit of one linearized pass
  EXPECT_NEAR(second, inside, 0.01f) << "the second cell from the wall is corrected as an inside cell";
}

TEST(DensityCorrection, ThreePassesRemoveAOneCellExcess) {
  for (int cell_x : {4, 8, 9}) EXPECT_LT(one_cell_excess_after_correction(cell_x, 3), 1.07f) << "x = " << cell_x;
}

}  // namespace
}  // namespace flipcore
