// The density correction as its authors run it (docs/method.md stages 1, 2, 8):
// bounded two-sided error, ghost density at solids, the half-spacing wall
// margin, resampling of degenerate cells and its diagnostics.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

float max_density(const State& s) { return *std::max_element(s.density.data.begin(), s.density.data.end()); }

testing::Scene correction_scene(int n, double h) {
  testing::Scene s = testing::make_scene(n, n, n, h);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::always;
  s.config.density_correction.solve = {1e-6, 500, Preconditioner::mic0};
  return s;
}

// Regular lattice of `per_axis`^3 particles per cell filling [lo, hi) (in cells).
void add_lattice(testing::Scene& s, int per_axis, const int lo[3], const int hi[3]) {
  const double d = s.config.h / per_axis;
  for (int k = lo[2] * per_axis; k < hi[2] * per_axis; ++k)
    for (int j = lo[1] * per_axis; j < hi[1] * per_axis; ++j)
      for (int i = lo[0] * per_axis; i < hi[0] * per_axis; ++i) {
        for (int v : {i, j, k}) s.positions.push_back(float((v + 0.5) * d));
        for (int a = 0; a < 3; ++a) s.velocities.push_back(0.0f);
      }
}

TEST(IdpBoundedError, PackedBlobNeverGetsDenserThanItStarted) {
  testing::Scene s = correction_scene(10, 0.01);
  s.config.particles_per_cell = 8;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.05, 0.05, 0.05}, 4.4);
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  const float start = max_density(solver.state());
  ASSERT_GT(start, 4.0f);
  for (int n = 0; n < 12; ++n) {
    solver.step();
    solver.run_stage(Stage::density_estimate);
    EXPECT_LE(max_density(solver.state()), 1.01f * start) << "step " << n;
  }
}

void thin_cell_box(testing::Scene& s) {
  s.config.particles_per_cell = 8;
  s.config.gravity = {0.0, 0.0, 0.0};
  const int lo[3] = {0, 0, 0}, hi[3] = {6, 6, 6};
  add_lattice(s, 2, lo, hi);
  // Remove every other particle of cell (3, 3, 3).
  std::vector<float> x, v;
  int seen = 0;
  for (std::size_t q = 0; q < s.count(); ++q) {
    bool in = true;
    for (int a = 0; a < 3; ++a) in = in && int(s.positions[3 * q + a] / s.config.h) == 3;
    if (in && (seen++ % 2 == 0)) continue;
    for (int a = 0; a < 3; ++a) {
      x.push_back(s.positions[3 * q + a]);
      v.push_back(0.0f);
    }
  }
  s.positions = x;
  s.velocities = v;
}

TEST(IdpTwoSided, FillsAnUnderDenseInteriorCellCompressOnlyDoesNot) {
  for (DensitySides sides : {DensitySides::two_sided, DensitySides::compress_only}) {
    testing::Scene s = correction_scene(6, 0.01);
    s.config.density_correction.sides = sides;
    thin_cell_box(s);
    Solver solver = s.solver();
    solver.run_stage(Stage::density_estimate);
    const std::size_t c = solver.state().cells.index(3, 3, 3);
    const float before = solver.state().density[c];
    ASSERT_LT(before, 0.8f);
    for (int n = 0; n < 5; ++n) solver.step();
    solver.run_stage(Stage::density_estimate);
    const float after = solver.state().density[c];
    if (sides == DensitySides::two_sided) {
      EXPECT_GT(after, 0.95f);
    } else {
      EXPECT_NEAR(after, before, 1e-5);
    }
  }
}

// A lattice layer 3 cells deep on the floor of a 6^3 box, against the x = 0
// wall and (optionally) an obstacle filling x >= 4: every cell of it that does
// not touch air reads 1 (1, 2 and 3 walls: floor, edges, corners).
void expect_resting_layer_reads_one(int per_axis, bool obstacle) {
  testing::Scene s = correction_scene(6, 0.01);
  s.config.particles_per_cell = per_axis * per_axis * per_axis;
  if (obstacle) s.config.obstacles.push_back({{0.04, 0.0, 0.0}, {0.06, 0.06, 0.06}});
  const int lo[3] = {0, 0, 0}, hi[3] = {obstacle ? 4 : 6, 3, 6};
  add_lattice(s, per_axis, lo, hi);
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  const State& st = solver.state();
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < hi[0]; ++i)
        EXPECT_NEAR(st.density[st.cells.index(i, j, k)], 1.0f, 1e-5f) << i << " " << j << " " << k;
}

TEST(IdpGhostDensity, RestingLayerReadsOneNextToWalls8PerCell) { expect_resting_layer_reads_one(2, false); }
TEST(IdpGhostDensity, RestingLayerReadsOneNextToWalls27PerCell) { expect_resting_layer_reads_one(3, false); }
TEST(IdpGhostDensity, RestingLayerReadsOneNextToAnObstacle8PerCell) { expect_resting_layer_reads_one(2, true); }
TEST(IdpGhostDensity, RestingLayerReadsOneNextToAnObstacle27PerCell) { expect_resting_layer_reads_one(3, true); }

// The floor row of a resting 8-per-cell layer lifted from d/2 = h/4 to 0.45 h,
// still inside the floor's half cell. The wall mirrors the particles, so the
// floor cells still read 1 and the correction leaves the row where it is. A
// fixed ghost density with the wall weight dropped read 1.075 there, rising as
// the row left the wall, so the correction pushed wall rows inward (dam break:
// the wall column's depth read 0.161 instead of 0.172).
TEST(IdpWalls, LiftedFloorRowStillReadsOneAndIsNotPushed) {
  testing::Scene s = correction_scene(6, 0.01);
  s.config.particles_per_cell = 8;
  s.config.gravity = {0.0, 0.0, 0.0};
  const int lo[3] = {0, 0, 0}, hi[3] = {6, 3, 6};
  add_lattice(s, 2, lo, hi);
  const float lifted = float(0.45 * s.config.h);
  for (std::size_t q = 0; q < s.count(); ++q)
    if (s.positions[3 * q + 1] < 0.5f * s.config.h) s.positions[3 * q + 1] = lifted;
  Solver solver = s.solver();
  solver.run_stage(Stage::density_estimate);
  const State& st = solver.state();
  for (int k = 0; k < 6; ++k)
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(st.density[st.cells.index(i, 0, k)], 1.0f, 1e-5f) << i << " " << k;
  for (int n = 0; n < 5; ++n) solver.step();
  const Particles& p = solver.state().particles;
  float highest = 0.0f;
  for (std::size_t q = 0; q < p.count; ++q)
    if (p.pos(1)[q] < 0.5f * s.config.h) highest = std::max(highest, p.pos(1)[q]);
  EXPECT_LE(highest, lifted + 1e-3f * float(s.config.h));
}

TEST(IdpWalls, ParticlesKeepHalfASpacingFromWallsAndObstacleFaces) {
  testing::Scene s = correction_scene(12, 0.01);
  s.config.particles_per_cell = 8;
  const SolidBox box{{0.06, 0.0, 0.0}, {0.08, 0.03, 0.12}};
  s.config.obstacles.push_back(box);
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.05, 0.08, 0.12}, 1.5);
  Solver solver = s.solver();
  const double m = 0.5 * s.config.h / 2.0, slack = 1e-6;
  for (int n = 0; n < 40; ++n) {
    solver.step();
    const State& st = solver.state();
    // The correction's displacement is zero normal to every solid face.
    for (int a = 0; a < 3; ++a)
      for (std::size_t f = 0; f < st.face_flags[a].size(); ++f)
        if (st.face_flags[a][f] & kFaceSolid) {
          ASSERT_EQ(st.dc->displacement[a][f], 0.0f);
        }
    const Particles& p = st.particles;
    for (std::size_t q = 0; q < p.count; ++q) {
      bool near_box = true;
      for (int a = 0; a < 3; ++a) {
        const double x = p.pos(a)[q];
        ASSERT_GE(x, m - slack);
        ASSERT_LE(x, st.extent[a] - m + slack);
        near_box = near_box && x > box.min[a] - m + slack && x < box.max[a] + m - slack;
      }
      ASSERT_FALSE(near_box) << "particle " << q << " step " << n;
    }
  }
}

testing::Scene stacked_cell(bool resample) {
  testing::Scene s = correction_scene(8, 0.01);
  s.config.particles_per_cell = 8;
  s.config.gravity = {0.0, 0.0, 0.0};
  s.config.density_correction.resample = resample;
  for (int q = 0; q < 30; ++q)
    for (int a = 0; a < 3; ++a) {
      s.positions.push_back(0.045f);  // the centre of cell (4, 4, 4)
      s.velocities.push_back(0.0f);
    }
  return s;
}

TEST(IdpResample, StackedParticlesAreSpreadOverTheirCellDeterministically) {
  Solver first = stacked_cell(true).solver(), second = stacked_cell(true).solver(2);
  first.step();
  second.step();
  EXPECT_EQ(first.state().stats.dc_resampled_cells, 1);
  EXPECT_GT(first.state().stats.dc_max_displacement, 0.0);
  const Particles& p = first.state().particles;
  ASSERT_EQ(p.count, 30u);
  double closest = 1e9;
  for (std::size_t a = 0; a < p.count; ++a)
    for (std::size_t b = a + 1; b < p.count; ++b) {
      double d2 = 0.0;
      for (int ax = 0; ax < 3; ++ax) d2 += std::pow(double(p.pos(ax)[a]) - p.pos(ax)[b], 2);
      closest = std::min(closest, std::sqrt(d2));
    }
  EXPECT_GT(closest, 0.05 * 0.01);
  EXPECT_EQ(first.state().particles.position, second.state().particles.position);  // 1 and 2 threads

  Solver off = stacked_cell(false).solver();
  off.step();
  EXPECT_EQ(off.state().stats.dc_resampled_cells, 0);
  const Particles& o = off.state().particles;
  for (std::size_t q = 1; q < o.count; ++q)
    for (int a = 0; a < 3; ++a) ASSERT_EQ(o.pos(a)[q], o.pos(a)[0]);  // nothing separates them
}

}  // namespace
}  // namespace flipcore
