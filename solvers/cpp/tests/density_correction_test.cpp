#include <gtest/gtest.h>

#include <algorithm>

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

TEST(DensityCorrection, LocalScopeSolvesOnlyNearTriggeredCells) {
  testing::Scene s = testing::make_scene(16, 8, 8, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.scope = DensityScope::local;
  s.config.density_correction.margin = 1;
  s.config.density_correction.alpha = 2.0;  // the jittered calm layer stays below
  testing::add_box(s, {0.0, 0.0, 0.0}, {1.6, 0.2, 0.8});       // a calm layer
  testing::add_box(s, {0.0, 0.2, 0.0}, {0.2, 0.4, 0.2}, 4.0, {0, 0, 0}, 3);  // one packed column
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

TEST(DensityCorrection, VelocitiesAreNotChanged) {
  testing::Scene s = testing::make_scene(8, 8, 8, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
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

}  // namespace
}  // namespace flipcore
