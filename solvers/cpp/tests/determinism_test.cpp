#include <gtest/gtest.h>

#include "scene.hpp"

namespace flipcore {
namespace {

testing::Scene busy_scene() {
  testing::Scene s = testing::make_scene(14, 10, 8, 0.05);
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.obstacles.push_back({{0.45, 0.0, 0.0}, {0.55, 0.15, 0.4}});
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.2, 0.3, 0.25}, 2.0);
  return s;
}

std::vector<float> run(const testing::Scene& s, int threads, int steps) {
  Solver solver = s.solver(threads);
  for (int n = 0; n < steps; ++n) solver.step();
  const Particles& p = solver.state().particles;
  std::vector<float> out(p.position);
  out.insert(out.end(), p.velocity.begin(), p.velocity.end());
  for (const Field<float>& f : solver.state().velocity) out.insert(out.end(), f.data.begin(), f.data.end());
  out.insert(out.end(), solver.state().pressure.data.begin(), solver.state().pressure.data.end());
  return out;
}

TEST(Determinism, FixedThreadCountGivesBitIdenticalResults) {
  const testing::Scene s = busy_scene();
  EXPECT_EQ(run(s, 2, 8), run(s, 2, 8));
}

// Slab-coloured scatter and block-ordered reductions make the thread count irrelevant.
TEST(Determinism, OneAndTwoThreadsGiveBitIdenticalResults) {
  const testing::Scene s = busy_scene();
  EXPECT_EQ(run(s, 1, 8), run(s, 2, 8));
}

// Above 65,536 particles the sort, splat, P2G and the grid loops run in
// parallel regions (parallel.hpp): a corner blob dense enough for the density
// correction, as in cases/dense_blob; three threads split the rows unevenly.
TEST(Determinism, ThreadCountIrrelevantAboveTheParallelThreshold) {
  testing::Scene s = testing::make_scene(20, 20, 20, 0.05);
  s.config.particles_per_cell = 14;
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.alpha = 1.2;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.55, 0.55, 0.55}, 4.4);
  ASSERT_GT(s.count(), std::size_t(65536));
  const std::vector<float> one = run(s, 1, 3);
  EXPECT_EQ(one, run(s, 2, 3));
  EXPECT_EQ(one, run(s, 3, 3));
}

}  // namespace
}  // namespace flipcore
