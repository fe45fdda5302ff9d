#include <gtest/gtest.h>

#include <cmath>

#include "scene.hpp"

namespace flipcore {
namespace {

double max_speed(const Particles& p) {
  double m = 0.0;
  for (std::size_t q = 0; q < p.count; ++q)
    m = std::max(m, std::sqrt(double(p.vel(0)[q]) * p.vel(0)[q] + double(p.vel(1)[q]) * p.vel(1)[q] +
                              double(p.vel(2)[q]) * p.vel(2)[q]));
  return m;
}

void expect_still(Transfer transfer, Advection advection) {
  testing::Scene s = testing::make_scene(8, 10, 4, 0.05);
  s.config.transfer = transfer;
  s.config.advection = advection;
  s.config.dt_max = 0.005;
  s.config.output_every = 0.1;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.4, 0.25, 0.2});
  Solver solver = s.solver();
  solver.advance_to(1.0);
  EXPECT_DOUBLE_EQ(solver.time(), 1.0);
  EXPECT_LT(max_speed(solver.state().particles), 1e-3);
}

TEST(StillTank, StaysStillFlipRk2) { expect_still(Transfer::flip, Advection::rk2); }
TEST(StillTank, StaysStillPicEuler) { expect_still(Transfer::pic, Advection::euler); }
TEST(StillTank, StaysStillApicRk2) { expect_still(Transfer::apic, Advection::rk2); }

TEST(TimeStep, StepsLandOnEveryOutputTime) {
  testing::Scene s = testing::make_scene(8, 10, 4, 0.05);
  s.config.dt_max = 0.004;
  s.config.output_every = 0.01;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.2, 0.4, 0.2});
  Solver solver = s.solver();
  int landed = 0;
  for (int n = 0; n < 40; ++n) {
    const StepStats& st = solver.step();
    EXPECT_LE(st.dt, s.config.dt_max);
    EXPECT_LE(st.dt, st.cfl_dt * (1 + 1e-12));
    const double k = st.time / s.config.output_every;
    if (std::abs(k - std::round(k)) < 1e-9) ++landed;
  }
  EXPECT_GE(landed, int(solver.time() / s.config.output_every) - 1);
}

}  // namespace
}  // namespace flipcore
