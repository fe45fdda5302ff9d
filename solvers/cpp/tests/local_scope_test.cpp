// The density correction's local scope (local_scope.cpp): the window is the
// triggered cells grown by `margin` cells (a box), within the global solve's
// cells; only the particles within one cell of it are listed to move.
#include <gtest/gtest.h>

#include <algorithm>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

// A 12^3 box of resting fluid with the correction on, after one density estimate.
Solver resting_box(int margin) {
  testing::Scene s = testing::make_scene(12, 12, 12, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.scope = DensityScope::local;
  s.config.density_correction.margin = margin;
  testing::add_box(s, {0.0, 0.0, 0.0}, {1.2, 1.2, 1.2});
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  return solver;
}

long count_set(const std::vector<std::uint8_t>& cells) { return long(std::count(cells.begin(), cells.end(), 1)); }

TEST(LocalScope, WindowIsABoxOfTwoMarginPlusOneCellsClippedAtTheDomain) {
  for (int margin : {0, 1, 2, 3}) {
    Solver solver = resting_box(margin);
    State& s = solver.mutable_state();
    std::fill(s.dc->solve_cell.data.begin(), s.dc->solve_cell.data.end(), std::uint8_t{1});
    std::fill(s.dc->triggered.data.begin(), s.dc->triggered.data.end(), std::uint8_t{0});
    s.dc->triggered[s.cells.index(7, 7, 5)] = 1;  // inside
    s.dc->triggered[s.cells.index(0, 0, 11)] = 1;  // a corner: clipped
    restrict_to_local_window(s);
    const long side = 2 * margin + 1, corner = margin + 1;
    EXPECT_EQ(count_set(s.dc->solve_cell.data), side * side * side + corner * corner * corner) << margin;
    EXPECT_TRUE(s.dc->solve_cell[s.cells.index(7 + margin, 7 - margin, 5 + margin)]) << margin;
    EXPECT_FALSE(s.dc->solve_cell[s.cells.index(7 + margin + 1, 7, 5)]) << margin;
  }
}

TEST(LocalScope, WindowKeepsOnlyCellsOfTheGlobalSolveSet) {
  Solver solver = resting_box(2);
  State& s = solver.mutable_state();
  std::fill(s.dc->solve_cell.data.begin(), s.dc->solve_cell.data.end(), std::uint8_t{1});
  std::fill(s.dc->triggered.data.begin(), s.dc->triggered.data.end(), std::uint8_t{0});
  for (int j = 0; j < 12; ++j)
    for (int i = 0; i < 12; ++i) s.dc->solve_cell[s.cells.index(i, j, 6)] = 0;  // a plane left out
  s.dc->triggered[s.cells.index(5, 5, 5)] = 1;
  s.dc->triggered[s.cells.index(8, 8, 6)] = 1;  // not a solve cell: seeds nothing
  restrict_to_local_window(s);
  EXPECT_EQ(count_set(s.dc->solve_cell.data), 5 * 5 * 4);  // z = 3..7 less the plane z = 6
}

TEST(LocalScope, ListsExactlyTheParticlesOfTheWindowsBoxGrownByOneCell) {
  Solver solver = resting_box(1);
  State& s = solver.mutable_state();
  std::fill(s.dc->solve_cell.data.begin(), s.dc->solve_cell.data.end(), std::uint8_t{0});
  s.dc->solve_cell[s.cells.index(5, 5, 5)] = 1;
  s.dc->solve_cell[s.cells.index(5, 6, 5)] = 1;  // the box: 5..5 x 5..6 x 5..5
  const std::vector<std::uint32_t>& listed = list_window_particles(s);
  std::vector<std::uint8_t> in_list(s.particles.count, 0);
  for (std::uint32_t q : listed) in_list[q] = 1;
  long expected = 0;
  for (std::size_t q = 0; q < s.particles.count; ++q) {
    bool near = true;
    for (int a = 0; a < 3; ++a) {
      const int cell = int(s.particles.pos(a)[q] / 0.1f);
      near = near && cell >= 4 && cell <= (a == 1 ? 7 : 6);
    }
    expected += near;
    EXPECT_EQ(bool(in_list[q]), near) << q;
  }
  EXPECT_EQ(long(listed.size()), expected);
  EXPECT_GT(expected, 36 * 4);  // 8 particles per cell in the 3 x 4 x 3 cells around
}

// The local solve moves only listed particles, and moves them as a solve over
// all particles would: every unlisted particle's displacement is exactly 0.
TEST(LocalScope, UnlistedParticlesDoNotMoveAndTheBlobRelaxes) {
  testing::Scene s = testing::make_scene(16, 16, 4, 0.1);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.scope = DensityScope::local;
  s.config.density_correction.margin = 2;
  s.config.density_correction.alpha = 1.5;
  s.config.density_correction.passes = 1;  // window_particles is the last pass's list
  testing::add_box(s, {0.0, 0.0, 0.0}, {1.6, 0.8, 0.4});                        // resting layer
  testing::add_box(s, {0.7, 0.5, 0.0}, {0.9, 0.7, 0.4}, 3.0, {0, 0, 0}, 5);     // packed, inside it
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  const std::vector<float> before = solver.state().particles.position;
  const float max_before = *std::max_element(solver.state().density.data.begin(), solver.state().density.data.end());
  solver.run_stage(Stage::density_correction);
  const State& st = solver.state();
  ASSERT_TRUE(st.stats.dc_triggered);
  long fluid = 0;
  for (std::uint8_t t : st.cell_type.data) fluid += t == kFluid;
  EXPECT_LT(st.stats.dc_solve_cells, fluid / 3);
  const std::size_t n = st.particles.count;
  std::vector<std::uint8_t> listed(n, 0);
  for (std::uint32_t q : st.dc->window_particles) listed[q] = 1;
  long moved = 0;
  for (std::size_t q = 0; q < n; ++q) {
    bool same = true;
    for (int a = 0; a < 3; ++a) same = same && st.particles.position[a * n + q] == before[a * n + q];
    if (!listed[q]) {
      EXPECT_TRUE(same) << q;
    }
    moved += !same;
  }
  EXPECT_GT(moved, 0);
  EXPECT_LT(long(st.dc->window_particles.size()), long(n) / 2);
  solver.run_stage(Stage::density_estimate);
  const float max_after = *std::max_element(st.density.data.begin(), st.density.data.end());
  EXPECT_LT(max_after, max_before - 0.3f) << max_before << " -> " << max_after;
}

// The shortcut that keeps the sort after a local move never says "still
// sorted" where the full check would not (so P2G sees the same order).
TEST(LocalScope, SortShortcutImpliesTheFullCheck) {
  testing::Scene s = testing::make_scene(16, 16, 4, 0.01);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.scope = DensityScope::local;
  s.config.density_correction.alpha = 1.2;
  s.config.dt_max = 0.005;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.16, 0.05, 0.04});
  testing::add_box(s, {0.06, 0.07, 0.0}, {0.10, 0.11, 0.04}, 3.0, {0, 0, 0}, 4);
  Solver solver = s.solver();
  long shortcut = 0, corrected = 0;
  for (int n = 0; n < 25; ++n) {
    solver.step();  // ends with the estimate and the correction: the state P2G of the next step sorts from
    const State& st = solver.state();
    if (st.stats.dc_triggered && st.stats.dc_iterations > 0) {
      ++corrected;
      const bool fast = window_particles_stay_near_their_cells(st);
      shortcut += fast;
      if (fast) {
        EXPECT_TRUE(particles_stay_in_sorted_slabs(st)) << n;
      }
    }
  }
  EXPECT_GT(corrected, 5);
  EXPECT_GT(shortcut, 0);  // the shortcut was taken
}

}  // namespace
}  // namespace flipcore
