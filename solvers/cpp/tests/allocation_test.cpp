// No heap allocation inside Solver::step() once the first steps have sized
// every buffer: operator new is replaced in this executable by one that
// counts while `counting` is set (std::vector and every other C++ allocation
// goes through it).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <new>

#include "multigrid.hpp"
#include "poisson.hpp"
#include "scene.hpp"

namespace {

std::atomic<bool> counting{false};
std::atomic<long> allocations{0};

void* counted_allocation(std::size_t size, std::size_t alignment) {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1, std::memory_order_relaxed);
  void* p = nullptr;
  if (alignment <= alignof(std::max_align_t)) p = std::malloc(size ? size : 1);
  else if (posix_memalign(&p, alignment, size ? size : 1) != 0) p = nullptr;
  if (!p) throw std::bad_alloc();
  return p;
}

}  // namespace

void* operator new(std::size_t size) { return counted_allocation(size, 0); }
void* operator new[](std::size_t size) { return counted_allocation(size, 0); }
void* operator new(std::size_t size, std::align_val_t a) { return counted_allocation(size, std::size_t(a)); }
void* operator new[](std::size_t size, std::align_val_t a) { return counted_allocation(size, std::size_t(a)); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

namespace flipcore::testing {
namespace {

struct Variant {
  const char* name;
  Transfer transfer;
  DensityMode density;
  DensityScope scope;
  int threads;
  int cells = 16;  // per axis; 48 makes the grid loops (extrapolation, dilation) run in parallel too
  bool into_tank = false;  // the blob falls into a resting layer: the local window grows on impact
  double resample_above = 0.0;  // > 1: set it (low, so cells are resampled during the counted steps)
  bool viscous = false;  // viscosity on, all domain walls no-slip (ghost faces in the viscous solve)
  ViscosityMethod viscosity_method = ViscosityMethod::implicit;
  bool multigrid_warm = false;  // pressure: multigrid preconditioner and warm start
};

class AllocationFree : public ::testing::TestWithParam<Variant> {};

// A packed blob in a corner (the density correction runs and moves particles),
// 16^3 (or 48^3) cells; the steps after the warm-up must not allocate.
TEST_P(AllocationFree, StepsAfterTheFirstDoNotAllocate) {
  const Variant& v = GetParam();
  Scene scene = make_scene(v.cells, v.cells, v.cells, 0.01);
  scene.config.particles_per_cell = 8;
  scene.config.transfer = v.transfer;
  scene.config.density_correction_on = v.density != DensityMode::off;
  scene.config.density_correction.mode = v.density;
  scene.config.density_correction.scope = v.scope;
  scene.config.density_correction.alpha = 1.2;
  scene.config.density_correction.solve = {1e-4, 200, Preconditioner::mic0};
  scene.config.pressure = {1e-5, 500, Preconditioner::mic0};
  scene.config.pressure.multigrid = scene.config.pressure_warm_start = v.multigrid_warm;
  scene.config.dt_max = 0.005;
  if (v.resample_above > 1.0) scene.config.density_correction.resample_above = v.resample_above;
  if (v.viscous) {
    scene.config.viscosity_on = true;
    scene.config.viscosity = 0.01;  // nu dt / h^2 = 0.5 at dt_max: 3 explicit sub-steps
    scene.config.viscosity_method = v.viscosity_method;
    scene.config.viscosity_solve = {1e-5, 200, Preconditioner::mic0};
    scene.config.no_slip_walls = {true, true, true};
  }
  if (v.into_tank) {
    add_box(scene, {0, 0, 0}, {0.16, 0.04, 0.16});
    add_box(scene, {0.06, 0.06, 0.06}, {0.10, 0.10, 0.10}, 3.0, {0, 0, 0}, 2);
  } else {
    add_box(scene, {0, 0, 0}, {0.08, 0.08, 0.08}, 3.0);
  }
  Solver solver = scene.solver(v.threads);
  for (int n = 0; n < 5; ++n) solver.step();
  allocations = 0;
  counting = true;
  long dc_steps = 0, resampled = 0, viscosity_iterations = 0;
  for (int n = 0; n < 10; ++n) {
    const StepStats& st = solver.step();
    dc_steps += st.dc_triggered;
    resampled += st.dc_resampled_cells;
    viscosity_iterations += st.viscosity_iterations;
  }
  counting = false;
  EXPECT_EQ(allocations.load(), 0) << v.name;
  if (v.resample_above > 1.0) {
    EXPECT_GT(resampled, 0);  // the resampling path was exercised
  }
  if (v.viscous && v.viscosity_method == ViscosityMethod::implicit) {
    EXPECT_GT(viscosity_iterations, 0);  // the viscous solve ran
  }
  if (v.density == DensityMode::always) {
    EXPECT_EQ(dc_steps, 10);  // the correction's path was exercised
  }
}

// Resampling sizes its buffers by the cell it re-places: a cell denser than any
// before, mid-run, must find them already reserved (for a cell of every particle).
TEST(AllocationFree, ResamplingACellDenserThanAnyBeforeDoesNotAllocate) {
  Scene scene = make_scene(16, 16, 16, 0.01);
  scene.config.particles_per_cell = 8;
  scene.config.density_correction_on = true;
  scene.config.density_correction.mode = DensityMode::always;
  scene.config.density_correction.resample_above = 1.5;
  scene.config.density_correction.passes = 1;  // particle_count below is then the step's stage-1 count
  scene.config.density_correction.solve = {1e-4, 200, Preconditioner::mic0};
  scene.config.pressure = {1e-5, 500, Preconditioner::mic0};
  scene.config.dt_max = 0.005;
  add_box(scene, {0, 0, 0}, {0.08, 0.08, 0.08}, 3.0);
  Solver solver = scene.solver(1);
  long resampled_before = 0;
  for (int n = 0; n < 5; ++n) resampled_before += solver.step().dc_resampled_cells;
  ASSERT_GT(resampled_before, 0);  // the buffers have been used (and, unreserved, grown) already
  State& state = solver.mutable_state();
  int densest_before = 0;
  for (std::int32_t count : state.particle_count.data) densest_before = std::max(densest_before, int(count));
  // Stack 800 particles on a 4 x 10 x 20 lattice inside cell (2, 2, 2), in the blob.
  const std::size_t piled = 800;
  ASSERT_GT(piled, std::size_t(densest_before));
  for (std::size_t q = 0; q < piled; ++q) {
    const double at[3] = {double(q % 4) / 4, double(q / 4 % 10) / 10, double(q / 40) / 20};
    for (int a = 0; a < 3; ++a) state.particles.pos(a)[q] = float((2.0 + 0.05 + 0.9 * at[a]) * state.h);
  }
  allocations = 0;
  counting = true;
  const StepStats& st = solver.step();
  counting = false;
  EXPECT_GE(state.particle_count.at(2, 2, 2), std::int32_t(piled));  // the step saw the stacked cell
  EXPECT_GT(st.dc_resampled_cells, 0);
  EXPECT_EQ(allocations.load(), 0);
}

// A pressure-like system above kParallelUnknowns (4096; poisson.cpp) unknowns:
// a 24^3 box, full but for its top plane, every face between two unknowns
// open, so that its solves may run on two threads.
void fill_tank_system(PoissonWorkspace& ws) {
  const Dims d{24, 24, 24};
  ws.reset(d, 0.0);
  for (int k = 0; k + 1 < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const std::size_t c = d.index(i, j, k);
        ws.unknown[c] = 1;
        ws.b[c] = double((i * 7 + j * 3 + k) % 5) - 2.0;
        const int at[3] = {i, j, k}, n[3] = {d.nx, d.ny, d.nz - 1};
        for (int a = 0; a < 3; ++a) {
          if (at[a] > 0) ws.open[c] |= neighbour_bit(a, 0);
          if (at[a] + 1 < n[a]) ws.open[c] |= neighbour_bit(a, 1);
        }
      }
  ws.finalize(2);
}

// The per-kind tuner switches a workspace's solves between one thread and
// two (a probe every 16th solve; pressure and correction share a workspace),
// and a two-thread solve plans a pipelined schedule with its own progress
// counters: once both teams have run, switching again must not allocate. The
// tuner's costs are set before each solve so that it picks the team wanted.
TEST(AllocationFree, TwoThreadSolvesSwitchingTeamsDoNotAllocate) {
  PoissonWorkspace ws;
  const SolveSettings settings{1e-6, 60, Preconditioner::mic0};
  const auto solve_on = [&](int team) {
    fill_tank_system(ws);
    PoissonWorkspace::Tuning& tuning = ws.tuning[int(SolveKind::pressure)];
    tuning.cost_ns[0] = team == 1 ? 1.0 : 2.0;
    tuning.cost_ns[1] = team == 1 ? 2.0 : 1.0;
    tuning.solves = 1;  // not a probe: the cheaper team runs
    return solve_pcg(ws, SolveKind::pressure, settings, 2);
  };
  for (const int team : {2, 1}) ASSERT_EQ(solve_on(team).threads, team);
  ASSERT_GT(ws.cells.size(), std::size_t(4096));
  allocations = 0;
  counting = true;
  int switches = 0, last = 1;
  for (const int team : {2, 1, 2, 2, 1, 1, 2, 1}) {
    const SolveResult r = solve_on(team);
    EXPECT_EQ(r.threads, team);
    EXPECT_GT(r.iterations, 0);
    switches += r.threads != last;
    last = r.threads;
  }
  counting = false;
  EXPECT_EQ(switches, 6);
  EXPECT_EQ(allocations.load(), 0);
}

INSTANTIATE_TEST_SUITE_P(
    Scenes, AllocationFree,
    ::testing::Values(Variant{"flip_dc_always_1", Transfer::flip, DensityMode::always, DensityScope::global, 1},
                      Variant{"flip_dc_always_2", Transfer::flip, DensityMode::always, DensityScope::global, 2},
                      Variant{"flip_dc_local_2", Transfer::flip, DensityMode::always, DensityScope::local, 2},
                      Variant{"apic_adaptive_2", Transfer::apic, DensityMode::adaptive, DensityScope::global, 2},
                      Variant{"pic_no_dc_1", Transfer::pic, DensityMode::off, DensityScope::global, 1},
                      Variant{"large_grid_local_2", Transfer::flip, DensityMode::always, DensityScope::local, 2, 48},
                      Variant{"blob_into_tank_local_1", Transfer::flip, DensityMode::adaptive, DensityScope::local, 1,
                              16, true},
                      Variant{"flip_dc_resample_1", Transfer::flip, DensityMode::always, DensityScope::global, 1,
                              16, false, 1.05},
                      Variant{"flip_viscous_no_slip_implicit_2", Transfer::flip, DensityMode::off,
                              DensityScope::global, 2, 16, false, 0.0, true, ViscosityMethod::implicit},
                      Variant{"apic_viscous_no_slip_explicit_1", Transfer::apic, DensityMode::off,
                              DensityScope::global, 1, 16, false, 0.0, true, ViscosityMethod::explicit_},
                      Variant{"multigrid_warm_into_tank_2", Transfer::flip, DensityMode::adaptive,
                              DensityScope::global, 2, 48, true, 0.0, false, ViscosityMethod::implicit, true}),
    [](const ::testing::TestParamInfo<Variant>& info) { return std::string(info.param.name); });

}  // namespace
// Solver::memory() counts every per-particle buffer: with the density
// correction, local scope and resampling on, the local particle list (4 B) and
// the resampling buffers (the sub-cell order, at least 4 B, and the rows,
// 4 B) are on top of the 52 B of the particle arrays, and the whole stays
// within 100 B per particle.
TEST(MemoryUse, CountsTheDensityCorrectionBuffersAndStaysWithin100BytesPerParticle) {
  Scene scene = make_scene(16, 16, 16, 0.01);
  scene.config.particles_per_cell = 8;
  add_box(scene, {0, 0, 0}, {0.08, 0.08, 0.08}, 3.0);
  Solver plain = scene.solver(1);
  for (int n = 0; n < 3; ++n) plain.step();
  scene.config.density_correction_on = true;
  scene.config.density_correction.mode = DensityMode::always;
  scene.config.density_correction.scope = DensityScope::local;
  scene.config.density_correction.resample_above = 1.5;
  Solver corrected = scene.solver(1);
  for (int n = 0; n < 3; ++n) corrected.step();
  const double n = double(scene.positions.size() / 3);
  const double plain_per_particle = double(plain.memory().particle_bytes) / n;
  const double corrected_per_particle = double(corrected.memory().particle_bytes) / n;
  EXPECT_GE(corrected_per_particle - plain_per_particle, 12.0);  // list 4, rows 4, order >= 4
  EXPECT_LE(corrected_per_particle, 100.0);
}

}  // namespace flipcore::testing

namespace flipcore::testing {
namespace {

std::size_t level_lower_bound(const MultigridLevel& l) {
  return l.type.size() + 4 * (l.compact.size() + l.cells.size() + l.neighbours.size() + l.parent.size()) +
         8 * (l.diagonal.size() + l.x.size() + l.b.size() + l.residual.size());
}

// Solver::memory() counts the Poisson workspace's solve-time buffers too: the
// sweep schedule and progress, the dot partials, and with the
// multigrid preconditioner every level's labels, operators and vectors.
TEST(MemoryUse, CountsTheMultigridLevelsAndTheSweepBuffers) {
  Scene scene = make_scene(32, 32, 32, 0.01);
  scene.config.particles_per_cell = 8;
  add_box(scene, {0, 0, 0}, {0.2, 0.2, 0.2});
  Solver mic = scene.solver(2);
  scene.config.pressure.multigrid = true;
  Solver mg = scene.solver(2);
  for (int n = 0; n < 2; ++n) {
    mic.step();
    mg.step();
  }
  const PoissonWorkspace& w = *mg.state().poisson;
  ASSERT_TRUE(w.multigrid);
  ASSERT_GT(w.multigrid->levels.size(), 1u);
  std::size_t levels = 0;
  for (const MultigridLevel& l : w.multigrid->levels) levels += level_lower_bound(l);
  EXPECT_GE(mg.memory().grid_bytes, mic.memory().grid_bytes + levels);
  const std::size_t solve_time = 4 * (w.sweep_rows.size() + w.sweep_groups.size()) +
                                 8 * (w.partial[0].size() + w.partial[1].size() + w.partial[2].size());
  ASSERT_GT(solve_time, 0u);
  std::size_t arrays = w.open.capacity() + w.unknown.capacity() +
                       4 * (w.cells.capacity() + w.compact.capacity() + w.neighbours.capacity());
  for (const std::vector<double>* v : {&w.x, &w.b, &w.diagonal, &w.precon, &w.xc, &w.bc, &w.r, &w.z, &w.s, &w.q, &w.w})
    arrays += 8 * v->capacity();
  EXPECT_GE(memory_bytes(w), arrays + solve_time);
}

}  // namespace
}  // namespace flipcore::testing
