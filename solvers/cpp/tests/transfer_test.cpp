#include <gtest/gtest.h>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

// Particles two cells clear of the walls, where the solid faces are zeroed.
testing::Scene uniform_flow_scene(Transfer transfer) {
  testing::Scene s = testing::make_scene(10, 8, 6, 0.1);
  s.config.transfer = transfer;
  s.config.gravity_on = false;
  s.config.pressure_on = false;
  testing::add_box(s, {0.2, 0.2, 0.2}, {0.8, 0.6, 0.4}, 1.0, {0.3, -0.2, 0.125});
  return s;
}

void expect_uniform_after_round_trip(Transfer transfer) {
  const testing::Scene scene = uniform_flow_scene(transfer);
  Solver solver = scene.solver();
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::p2g);
  solver.run_stage(Stage::g2p);
  const Particles& p = solver.state().particles;
  ASSERT_EQ(p.count, scene.count());
  for (std::size_t q = 0; q < p.count; ++q) {
    EXPECT_EQ(p.vel(0)[q], 0.3f);
    EXPECT_EQ(p.vel(1)[q], -0.2f);
    EXPECT_EQ(p.vel(2)[q], 0.125f);
  }
}

TEST(Transfer, PicP2gThenG2pReproducesUniformFlowExactly) { expect_uniform_after_round_trip(Transfer::pic); }
TEST(Transfer, FlipP2gThenG2pReproducesUniformFlowExactly) { expect_uniform_after_round_trip(Transfer::flip); }
TEST(Transfer, ApicP2gThenG2pReproducesUniformFlowExactly) { expect_uniform_after_round_trip(Transfer::apic); }

TEST(Transfer, StagesTheCaseDoesNotListAllocateNothing) {
  testing::Scene s = uniform_flow_scene(Transfer::pic);
  s.config.density_correction.mode = DensityMode::adaptive;  // mode set, effect not listed
  Solver solver = s.solver();
  solver.step();
  const State& st = solver.state();
  EXPECT_FALSE(st.dc);
  EXPECT_FALSE(st.poisson);
  EXPECT_TRUE(st.particles.affine.empty());
  for (int a = 0; a < 3; ++a) EXPECT_TRUE(st.velocity_old[a].empty());
  EXPECT_FALSE(st.stats.stage_ran[int(Stage::pressure)]);
  EXPECT_FALSE(st.stats.stage_ran[int(Stage::density_correction)]);
  EXPECT_FALSE(st.stats.stage_ran[int(Stage::forces)]);
  EXPECT_TRUE(st.stats.stage_ran[int(Stage::p2g)]);
}

}  // namespace
}  // namespace flipcore
