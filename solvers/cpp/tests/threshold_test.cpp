#include <gtest/gtest.h>

#include <cmath>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

TEST(Threshold, FiresExactlyWhenCellExceedsAlphaPlusBetaTimesCountRatio) {
  testing::Scene s = testing::make_scene(4, 1, 1, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.alpha = 1.25;
  s.config.density_correction.beta = 0.5;
  s.config.particles_per_cell = 8;
  Solver solver = s.solver();
  State& st = solver.mutable_state();
  // Cell 0: exactly at 1.25 + 0.5*4/8 = 1.5; cell 1: the next float above;
  // cell 2: above but AIR; cell 3: below with a larger count (threshold 1.75).
  const float at = 1.5f, above = std::nextafter(1.5f, 2.0f);
  const float density[4] = {at, above, 3.0f, 1.7f};
  const std::int32_t count[4] = {4, 4, 0, 8};
  const std::uint8_t type[4] = {kFluid, kFluid, kAir, kFluid};
  for (int i = 0; i < 4; ++i) {
    st.density[i] = density[i];
    st.particle_count[i] = count[i];
    st.cell_type[i] = type[i];
  }
  Field<std::uint8_t> triggered(st.cells, 0);
  EXPECT_EQ(mark_cells_over_threshold(st, triggered), 1);
  EXPECT_EQ(triggered[0], 0);
  EXPECT_EQ(triggered[1], 1);
  EXPECT_EQ(triggered[2], 0);
  EXPECT_EQ(triggered[3], 0);
  st.density[3] = std::nextafter(1.75f, 2.0f);
  EXPECT_EQ(mark_cells_over_threshold(st, triggered), 2);
  EXPECT_EQ(triggered[3], 1);
}

TEST(Threshold, AdaptiveModeRunsTheSolveOnlyWhenSomeCellIsOver) {
  for (double alpha : {1.05, 50.0}) {
    testing::Scene s = testing::make_scene(10, 10, 10, 0.1);
    s.config.density_correction_on = true;
    s.config.density_correction.mode = DensityMode::adaptive;
    s.config.density_correction.alpha = alpha;
    testing::add_box(s, {0.0, 0.0, 0.0}, {0.4, 0.4, 0.4}, 4.0);
    Solver solver = s.solver();
    const StepStats& st = solver.step();
    EXPECT_EQ(st.dc_triggered, st.dc_cells_over > 0) << "alpha " << alpha;
    EXPECT_EQ(st.dc_triggered, alpha < 4.0) << "alpha " << alpha;
    EXPECT_EQ(st.dc_solve_cells > 0, st.dc_triggered);
  }
}

}  // namespace
}  // namespace flipcore
