#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "parallel.hpp"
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

// A NaN is kept wherever it lies in a block (it used to be replaced by the
// next value), on one thread and on two.
TEST(ParallelMax, KeepsANaNAnywhere) {
  const std::size_t n = 10000;
  for (const std::size_t at : {std::size_t(0), std::size_t(1), std::size_t(4095), std::size_t(4096), n - 1})
    for (const int threads : {1, 2}) {
      const double m = parallel_max(n, threads, [&](std::size_t i) {
        return i == at ? std::numeric_limits<double>::quiet_NaN() : double(i % 97);
      });
      EXPECT_TRUE(std::isnan(m)) << "NaN at " << at << ", " << threads << " threads";
    }
  EXPECT_EQ(parallel_max(n, 2, [](std::size_t i) { return double(i % 97); }), 96.0);
}

// The step measures the largest particle speed inside the sort; a NaN velocity
// at the first, a middle or the last particle stops the step.
TEST(Determinism, ANaNVelocityAnywhereStopsTheStep) {
  const testing::Scene s = busy_scene();
  for (const int where : {0, 1, 2}) {
    Solver solver = s.solver(2);
    solver.step();
    State& st = solver.mutable_state();
    const std::size_t n = st.particles.count, q = where == 0 ? 0 : where == 1 ? n / 2 + 3 : n - 1;
    st.particles.vel(1)[q] = std::numeric_limits<float>::quiet_NaN();
    EXPECT_THROW(solver.step(), UnstableStep) << "particle " << q;
  }
}

}  // namespace
}  // namespace flipcore
