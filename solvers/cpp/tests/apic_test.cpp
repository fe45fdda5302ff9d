#include <gtest/gtest.h>

#include <array>

#include "flipcore/stages.hpp"
#include "scene.hpp"

namespace flipcore {
namespace {

struct Momenta {
  std::array<double, 3> linear{}, angular{};
};

// Particle momenta per unit mass, about the point `o`.
Momenta momenta(const Particles& p, const Vec3d& o) {
  Momenta m;
  for (std::size_t q = 0; q < p.count; ++q) {
    const double r[3] = {p.pos(0)[q] - o[0], p.pos(1)[q] - o[1], p.pos(2)[q] - o[2]};
    const double v[3] = {p.vel(0)[q], p.vel(1)[q], p.vel(2)[q]};
    for (int a = 0; a < 3; ++a) m.linear[a] += v[a];
    m.angular[0] += r[1] * v[2] - r[2] * v[1];
    m.angular[1] += r[2] * v[0] - r[0] * v[2];
    m.angular[2] += r[0] * v[1] - r[1] * v[0];
  }
  return m;
}

TEST(Apic, TransferKeepsLinearAndAngularMomentumOfRigidRotation) {
  testing::Scene s = testing::make_scene(12, 12, 12, 0.1);
  s.config.transfer = Transfer::apic;
  s.config.gravity_on = s.config.pressure_on = false;
  testing::add_box(s, {0.25, 0.25, 0.25}, {0.95, 0.95, 0.95});
  const Vec3d centre{0.6, 0.6, 0.6}, omega{0.5, -1.0, 2.0}, drift{0.1, 0.0, -0.05};
  // v = drift + omega x (x - centre); C = its (constant) gradient.
  for (std::size_t q = 0; q < s.count(); ++q) {
    const double r[3] = {s.positions[3 * q] - centre[0], s.positions[3 * q + 1] - centre[1],
                         s.positions[3 * q + 2] - centre[2]};
    s.velocities[3 * q + 0] = float(drift[0] + omega[1] * r[2] - omega[2] * r[1]);
    s.velocities[3 * q + 1] = float(drift[1] + omega[2] * r[0] - omega[0] * r[2]);
    s.velocities[3 * q + 2] = float(drift[2] + omega[0] * r[1] - omega[1] * r[0]);
  }
  Solver solver = s.solver();
  State& st = solver.mutable_state();
  const double grad[3][3] = {{0, -omega[2], omega[1]}, {omega[2], 0, -omega[0]}, {-omega[1], omega[0], 0}};
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      for (std::size_t q = 0; q < st.particles.count; ++q) st.particles.c(a, b)[q] = float(grad[a][b]);
  const Momenta before = momenta(st.particles, centre);
  solver.run_stage(Stage::density_estimate);
  solver.run_stage(Stage::p2g);
  solver.run_stage(Stage::g2p);
  const Momenta after = momenta(st.particles, centre);
  const double n = double(st.particles.count);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(after.linear[a], before.linear[a], 1e-5 * n) << "axis " << a;
    EXPECT_NEAR(after.angular[a], before.angular[a], 1e-5 * n) << "axis " << a;
  }
  EXPECT_GT(std::abs(before.angular[2]), 100.0 * 1e-5 * n);  // the test has something to lose
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(st.particles.c(a, b)[7], grad[a][b], 1e-4);
}

}  // namespace
}  // namespace flipcore
