#include "flipcore/solver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "flipcore/stages.hpp"
#include "parallel.hpp"
#include "poisson.hpp"

namespace flipcore {
namespace {

using Clock = std::chrono::steady_clock;

std::int64_t elapsed_ns(Clock::time_point since) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - since).count();
}

double max_particle_speed(const State& s) {
  const Particles& p = s.particles;
  return parallel_max(p.count, s.threads, [&](std::size_t q) {
    const double x = p.vel(0)[q], y = p.vel(1)[q], z = p.vel(2)[q];
    return std::sqrt(x * x + y * y + z * z);
  });
}

// The first multiple of output_every after t (never past time_end while t is before it).
double next_output_time(const Config& c, double t) {
  const double k = std::floor(t / c.output_every + 1e-9) + 1.0;
  double next = k * c.output_every;
  if (t < c.time_end * (1.0 - 1e-12) && next > c.time_end) next = c.time_end;
  return next;
}

std::string seconds(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g", value);
  return text;
}

template <typename T>
std::size_t bytes(const std::vector<T>& v) {
  return v.capacity() * sizeof(T);
}

}  // namespace

MemoryUse memory_use(const State& s) {
  MemoryUse m;
  const Particles& p = s.particles;
  m.particle_bytes = bytes(p.position) + bytes(p.velocity) + bytes(p.id) + bytes(p.affine) + bytes(s.sort.key) +
                     bytes(s.sort.source) + bytes(s.sort.scratch) + bytes(s.grid_velocity_at_particle);
  std::size_t g = bytes(s.sort.bucket_start) + bytes(s.sort.histogram) + bytes(s.obstacle_cell.data) +
                  bytes(s.cell_type.data) + bytes(s.projected_cell_type.data) +
                  bytes(s.particle_count.data) + bytes(s.weight_sum.data) +
                  bytes(s.density.data) + bytes(s.pressure.data);
  for (int a = 0; a < 3; ++a)
    g += bytes(s.velocity[a].data) + bytes(s.velocity_old[a].data) + bytes(s.flip_pairs[a]) + bytes(s.accumulator[a]) +
         bytes(s.face_flags[a].data) + bytes(s.face_valid[a].data);
  if (s.dc) {
    const DensityCorrectionBuffers& dc = *s.dc;
    // Per particle: the local scope's particle list and the resampling rows
    // and sub-cell order (reserved for a cell of every particle).
    m.particle_bytes += bytes(dc.window_particles) + bytes(dc.resample_rows) +
                        bytes(dc.resample_order);
    g += bytes(dc.solve_cell.data) + bytes(dc.triggered.data);
    for (const Field<float>& f : dc.displacement) g += bytes(f.data);
    for (const Field<std::uint8_t>& f : dc.window_scratch) g += bytes(f.data);
  }
  if (s.poisson) g += memory_bytes(*s.poisson);  // with the multigrid levels and sweep bounds
  m.grid_bytes = g;
  return m;
}

namespace {

// The step for particles whose largest speed is `max_speed`.
StepSize step_size(const State& s, double target_time, double max_speed) {
  const Config& c = s.config;
  StepSize out;
  out.max_speed = max_speed;
  if (!std::isfinite(out.max_speed))
    throw UnstableStep("a particle velocity is not finite at t = " + seconds(s.time) +
                       " s: the simulation is unstable");
  out.cfl_dt = out.max_speed > 0.0 ? c.cfl * s.h / out.max_speed : std::numeric_limits<double>::infinity();
  const double limit = std::min(out.cfl_dt, c.dt_max);
  if (limit < c.dt_min)
    throw UnstableStep("the CFL step " + seconds(limit) + " s is below dt_min " + seconds(c.dt_min) +
                       " s: the simulation is unstable");
  double land_on = next_output_time(c, s.time);
  if (target_time > s.time && target_time < land_on) land_on = target_time;
  out.dt = limit;
  if (land_on - s.time <= limit) {
    out.dt = land_on - s.time;
    out.capped = true;
    out.land_on = land_on;
  }
  return out;
}

}  // namespace

StepSize choose_time_step(const State& s, double target_time) {
  return step_size(s, target_time, max_particle_speed(s));
}

namespace {

// Every reduction of a step is over particles, cells or faces (of one component).
void reserve_step_scratch(const State& s) {
  reserve_reduction_scratch(std::max(s.particles.count, face_dims(s.cells, 0).size() + face_dims(s.cells, 1).size() +
                                                            face_dims(s.cells, 2).size()));
}

// The largest particle speed now: the one the last sort measured, unless a
// velocity changed since (resampling).
double current_max_speed(const State& s) {
  return s.sort.max_speed_current ? s.sort.max_speed : max_particle_speed(s);
}

}  // namespace

// Stage 1 on the initial particles: the first step's cell types, N_i and sort
// (docs/method.md, "Stages": a step ends with stages 1 and 2).
Solver::Solver(const Config& config, const float* positions, const float* velocities, std::size_t count,
               int threads) {
  initialize_state(state_, config, positions, velocities, count, threads);
  reserve_step_scratch(state_);
  density_estimate_stage(state_);
  state_.projected_cell_type.data = state_.cell_type.data;  // the view before any step
}

bool Solver::stage_enabled(Stage stage) const {
  const Config& c = state_.config;
  switch (stage) {
    case Stage::density_correction:
      return c.density_correction_on && c.density_correction.mode != DensityMode::off;
    case Stage::forces: return c.gravity_on;
    case Stage::viscosity: return c.viscosity_on;
    case Stage::pressure: return c.pressure_on;
    default: return stage != Stage::count;
  }
}

void Solver::timed(Stage stage, StageFunction run) {
  const auto start = Clock::now();
  run(state_);
  const int n = static_cast<int>(stage);
  state_.stats.stage_ns[n] = elapsed_ns(start);
  state_.stats.stage_ran[n] = true;
}

// The step of docs/method.md, stage by stage; a stage whose effect is off is
// skipped. Stages 3-8 use the estimate the previous step ended with (or the
// constructor's); the step ends with stage 1 on the moved particles and stage 2,
// so its recorded state is the corrected one, as in the IDP authors' loop.
const StepStats& Solver::step_towards(double target_time) {
  State& s = state_;
  const auto start = Clock::now();
  s.stats = StepStats{};
  s.stats.step = s.step + 1;
  reserve_step_scratch(s);
  if (!s.classified) density_estimate_stage(s);  // run_stage re-ran advect since
  const StepSize size = step_size(s, target_time, current_max_speed(s));
  s.stats.dt = size.dt;
  s.stats.cfl_dt = size.cfl_dt;
  s.stats.max_speed = size.max_speed;
  s.dt = size.dt;

  timed(Stage::p2g, particles_to_grid);                     // 3. particles -> faces
  if (stage_enabled(Stage::forces)) timed(Stage::forces, apply_gravity);              // 4. v += g dt
  if (stage_enabled(Stage::viscosity)) timed(Stage::viscosity, apply_viscosity);      //    optional
  if (stage_enabled(Stage::pressure)) timed(Stage::pressure, project_pressure);       // 5. projection
  timed(Stage::extrapolate, extrapolate_velocity);          // 6. into air, solid faces zeroed
  timed(Stage::g2p, grid_to_particles);                     // 7. PIC / FLIP / APIC
  timed(Stage::advect, advect_particles);                   // 8. move, keep inside
  s.projected_cell_type.data = s.cell_type.data;            // what the projection used (same size: no allocation)
  timed(Stage::density_estimate, density_estimate_stage);  // 1. rho/rho0, N_i, cell types of the moved particles
  if (stage_enabled(Stage::density_correction))
    timed(Stage::density_correction, correct_density);      // 2. threshold, density solve, moves

  s.time = size.capped ? size.land_on : s.time + size.dt;
  s.step += 1;
  s.stats.time = s.time;
  s.stats.total_ns = elapsed_ns(start);
  return s.stats;
}

const StepStats& Solver::step() { return step_towards(-1.0); }

std::vector<StepStats> Solver::advance_to(double t) {
  std::vector<StepStats> taken;
  while (state_.time < t) taken.push_back(step_towards(t));
  return taken;
}

std::int64_t Solver::run_stage(Stage stage) {
  if (!stage_enabled(stage))
    throw std::invalid_argument(std::string("stage '") + stage_name(stage) + "' is not enabled by this case");
  State& s = state_;  // the constructor ran stage 1
  if (s.dt <= 0.0) s.dt = choose_time_step(s, -1.0).dt;
  if (stage == Stage::p2g && !s.sort.valid) sort_particles_by_cell(s);
  // Indexed by Stage (stage_list.hpp): what run_stage re-runs.
  static constexpr StageFunction kRun[kStageCount] = {
      density_estimate_stage, correct_density,      particles_to_grid, apply_gravity,    apply_viscosity,
      project_pressure,       extrapolate_velocity, grid_to_particles, advect_particles};
  const auto start = Clock::now();
  kRun[static_cast<int>(stage)](s);
  const std::int64_t ns = elapsed_ns(start);
  // New velocities: the next step measures the speed again; new positions: it starts with stage 1.
  if (stage == Stage::g2p || stage == Stage::advect) s.sort.max_speed_current = false;
  if (stage == Stage::advect) s.classified = false;
  return ns;
}

}  // namespace flipcore
