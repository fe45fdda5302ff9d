#pragma once
// The solver: owns the state and runs the stages of docs/method.md, 3-8 then 1
// and 2 (Solver::step_towards, solver.cpp; stage 1 also once in the constructor),
// each timed in the step. No Python, no engine: embeddable as is.
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "flipcore/config.hpp"
#include "flipcore/state.hpp"
#include "flipcore/stats.hpp"

namespace flipcore {

// A step cannot be made stable (CFL step below dt_min, non-finite velocities).
class UnstableStep : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bytes held by the solver's buffers (vector capacities), split by what they scale with.
struct MemoryUse {
  std::size_t particle_bytes = 0;  // per-particle arrays: state, sort keys, scratch
  std::size_t grid_bytes = 0;      // per-cell and per-face arrays, solver workspaces
};
MemoryUse memory_use(const State& state);

struct StepSize {
  double dt = 0.0;
  double cfl_dt = 0.0;
  double max_speed = 0.0;
  bool capped = false;  // dt ends exactly on `land_on` (an output time or a target)
  double land_on = 0.0;
};

// dt = min(cfl h / max|v|, dt_max, next output time - t, target - t); throws UnstableStep.
StepSize choose_time_step(const State& state, double target_time);

class Solver {
 public:
  // positions, velocities: `count` rows of x, y, z. Throws std::invalid_argument.
  Solver(const Config& config, const float* positions, const float* velocities, std::size_t count,
         int threads = 1);

  const StepStats& step();
  // Steps until time() == t (the last step shortened to land on t).
  std::vector<StepStats> advance_to(double t);
  // Re-runs one stage on the current state (for micro-benchmarks); returns ns.
  std::int64_t run_stage(Stage stage);
  bool stage_enabled(Stage stage) const;

  void set_threads(int threads) { state_.threads = threads < 1 ? 1 : threads; }
  int threads() const { return state_.threads; }
  double time() const { return state_.time; }
  long steps() const { return state_.step; }
  const StepStats& last_stats() const { return state_.stats; }
  const State& state() const { return state_; }
  MemoryUse memory() const { return memory_use(state_); }
  State& mutable_state() { return state_; }

 private:
  using StageFunction = void (*)(State&);
  const StepStats& step_towards(double target_time);
  void timed(Stage stage, StageFunction run);
  State state_;
};

}  // namespace flipcore
