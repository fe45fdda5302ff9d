#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "scene.hpp"

namespace flipcore {
namespace {

struct StressCase {
  std::string name;
  std::function<testing::Scene()> build;
  int steps = 30;
};

testing::Scene packed_blob(double ratio, Transfer transfer, DensityScope scope) {
  testing::Scene s = testing::make_scene(12, 12, 12, 0.1);
  s.config.transfer = transfer;
  s.config.density_correction_on = true;
  s.config.density_correction.mode = DensityMode::adaptive;
  s.config.density_correction.scope = scope;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.3, 0.3, 0.3}, ratio);
  return s;
}

std::vector<StressCase> stress_cases() {
  std::vector<StressCase> cases;
  cases.push_back({"blob_packed_8x", [] { return packed_blob(8.0, Transfer::flip, DensityScope::global); }});
  cases.push_back({"blob_packed_8x_apic_local", [] { return packed_blob(8.0, Transfer::apic, DensityScope::local); }});
  cases.push_back({"fast_jet_into_wall", [] {
    testing::Scene s = testing::make_scene(16, 8, 8, 0.05);
    testing::add_box(s, {0.5, 0.15, 0.15}, {0.75, 0.25, 0.25}, 1.0, {40.0, 0.0, 0.0});
    return s;
  }});
  cases.push_back({"dt_far_above_cfl", [] {
    testing::Scene s = testing::make_scene(10, 10, 4, 0.1);
    s.config.dt_max = 10.0;
    s.config.cfl = 2.0;
    s.config.output_every = 50.0;
    testing::add_box(s, {0.0, 0.0, 0.0}, {0.5, 0.8, 0.4}, 1.0, {5.0, -3.0, 0.0});
    return s;
  }});
  cases.push_back({"all_particles_in_one_cell", [] {
    testing::Scene s = testing::make_scene(8, 8, 8, 0.1);
    s.config.density_correction_on = true;
    s.config.density_correction.mode = DensityMode::always;
    testing::add_box(s, {0.3, 0.3, 0.3}, {0.4, 0.4, 0.4}, 8.0);
    return s;
  }});
  cases.push_back({"one_particle", [] {
    testing::Scene s = testing::make_scene(6, 6, 6, 0.1);
    s.positions = {0.31f, 0.52f, 0.13f};
    s.velocities = {1.0f, 0.0f, -0.5f};
    return s;
  }});
  cases.push_back({"empty_domain", [] { return testing::make_scene(5, 4, 3, 0.1); }});
  cases.push_back({"fluid_touching_every_wall", [] {
    testing::Scene s = testing::make_scene(6, 6, 6, 0.1);
    s.config.advection = Advection::euler;
    testing::add_box(s, {0.0, 0.0, 0.0}, {0.6, 0.6, 0.6}, 1.0, {0.5, 0.0, -0.5});
    return s;
  }});
  cases.push_back({"tiny_grid_one_cell", [] {
    testing::Scene s = testing::make_scene(1, 1, 1, 0.1);
    testing::add_box(s, {0.0, 0.0, 0.0}, {0.1, 0.05, 0.1}, 2.0);
    return s;
  }});
  cases.push_back({"anisotropic_grid_long_x", [] {
    testing::Scene s = testing::make_scene(48, 3, 1, 0.02);
    testing::add_box(s, {0.0, 0.0, 0.0}, {0.3, 0.06, 0.02}, 1.0, {2.0, 0.0, 0.0});
    return s;
  }});
  cases.push_back({"anisotropic_grid_tall_y", [] {
    testing::Scene s = testing::make_scene(1, 40, 2, 0.02);
    s.config.viscosity_on = true;
    s.config.viscosity = 1e-3;
    testing::add_box(s, {0.0, 0.4, 0.0}, {0.02, 0.8, 0.04});
    return s;
  }});
  cases.push_back({"obstacle_in_the_flow", [] {
    testing::Scene s = testing::make_scene(16, 8, 4, 0.05);
    s.config.obstacles.push_back({{0.4, 0.0, 0.0}, {0.5, 0.15, 0.2}});
    s.config.obstacles.push_back({{0.5, 0.0, 0.0}, {0.55, 0.1, 0.2}});
    s.config.viscosity_on = true;
    s.config.viscosity = 1e-2;
    s.config.viscosity_method = ViscosityMethod::explicit_;
    testing::add_box(s, {0.0, 0.0, 0.0}, {0.3, 0.3, 0.2}, 1.0, {3.0, 0.0, 0.0});
    return s;
  }});
  return cases;
}

void PrintTo(const StressCase& c, std::ostream* os) { *os << c.name; }

// The stability invariants (finite state, particle count, every particle inside and out of
// solids, energy, volume, dt <= the CFL limit) are defined once, in harness/flipbench/stability.py,
// and asserted after every step of the stress cases of cases/stress/ and their variants (the
// counterparts of these scenes) for both solvers by tests/test_stress.py, and by the gate. What
// only this test covers: the scenes on two threads in the sanitizer build (ASan/UBSan report any
// out-of-bounds or undefined step), and particle identity, which the harness does not check:
// after the steps (sorting, resampling, the correction move) every id is held by one particle.
class Stress : public ::testing::TestWithParam<StressCase> {};

TEST_P(Stress, KeepsEveryParticleIdOnceOnTwoThreads) {
  const testing::Scene scene = GetParam().build();
  Solver solver = scene.solver(2);
  const std::size_t n = scene.count();
  for (int step = 0; step < GetParam().steps; ++step) solver.step();
  const State& s = solver.state();
  ASSERT_EQ(s.particles.count, n);
  std::vector<int> seen(n, 0);
  for (std::size_t q = 0; q < n; ++q) {
    ASSERT_LT(s.particles.id[q], n);
    ++seen[s.particles.id[q]];
  }
  for (std::size_t q = 0; q < n; ++q) ASSERT_EQ(seen[q], 1) << "id " << q;
}

INSTANTIATE_TEST_SUITE_P(Scenes, Stress, ::testing::ValuesIn(stress_cases()),
                         [](const ::testing::TestParamInfo<StressCase>& info) { return info.param.name; });

TEST(Stability, StepBelowDtMinRaisesInsteadOfBlowingUp) {
  testing::Scene s = testing::make_scene(8, 8, 8, 0.1);
  s.config.dt_min = 1e-3;
  testing::add_box(s, {0.0, 0.0, 0.0}, {0.4, 0.4, 0.4}, 1.0, {500.0, 0.0, 0.0});
  Solver solver = s.solver();
  EXPECT_THROW(solver.step(), UnstableStep);
  EXPECT_EQ(solver.steps(), 0);
}

TEST(Stability, BadInputIsRefusedWithAClearError) {
  testing::Scene s = testing::make_scene(4, 4, 4, 0.1);
  s.positions = {0.1f, 0.5f, 0.1f};  // y = 0.5 lies outside the 0.4 m domain
  s.velocities = {0.0f, 0.0f, 0.0f};
  EXPECT_THROW(s.solver(), std::invalid_argument);
  s.positions = {0.1f, 0.1f, 0.1f};
  s.velocities = {0.0f, NAN, 0.0f};
  EXPECT_THROW(s.solver(), std::invalid_argument);
  s.velocities = {0.0f, 0.0f, 0.0f};
  s.config.dt_min = 1.0;
  EXPECT_THROW(s.solver(), std::invalid_argument);
}

// Face indices are int32 in the batched stencils: a grid with 2^31 or more
// faces of one component is refused before anything is allocated, even when
// its cell count is below the cell limit.
TEST(Stability, GridWithTooManyFacesIsRefused) {
  Config c = testing::make_scene(4, 4, 4, 0.1).config;
  const auto message = [&]() -> std::string {
    try {
      validate(c);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  c.cells = {1024, 1024, 2046};  // (nx+1) ny nz = 2^31 - 2048, nx ny (nz+1) = 2^31 - 2^20
  EXPECT_EQ(message(), "");
  c.cells = {1024, 1024, 2047};  // nx ny (nz+1) = 2^31
  EXPECT_NE(message().find("too many faces"), std::string::npos) << message();
  c.cells = {2047, 1024, 1024};  // (nx+1) ny nz = 2^31
  EXPECT_NE(message().find("too many faces"), std::string::npos) << message();
  c.cells = {1290, 1290, 1290};  // 2146689000 cells (< 2^31), (nx+1) ny nz = 2148353100
  EXPECT_NE(message().find("too many faces"), std::string::npos) << message();
}

}  // namespace
}  // namespace flipcore
