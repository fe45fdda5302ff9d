#pragma once
// The eight stages of the step (plus optional viscosity), each a function of the
// state, one source file each; docs/method.md fixes what each one computes and
// Solver::step_towards (solver.cpp) runs 3-8, then 1 and 2 (stage_list.hpp numbers them).
#include <cstdint>

#include "flipcore/state.hpp"

namespace flipcore {

// 1. density_estimate (density.cpp, sort.cpp): sort particles by cell, count N_i, classify cells, splat
//    rho_i / rho0 with cell-centre weights.
void sort_particles_by_cell(State& state);
// After particles moved: whether each still lies in the slab it was sorted into,
// so the colored scatter stays race-free and deterministic without a new sort.
bool particles_stay_in_sorted_slabs(const State& state);
void classify_cells(State& state);
void estimate_density(State& state);
void density_estimate_stage(State& state);

// 2. density_correction (density_correction.cpp, thesis eqs. 17-19). The
//    threshold of eq. 17 (threshold.cpp):
inline bool exceeds_density_threshold(double ratio, std::int32_t count, double alpha, double beta,
                                      int max_count) {
  return ratio > alpha + beta * double(count) / double(max_count);
}
// Marks FLUID cells over the threshold in `triggered`; returns how many.
long mark_cells_over_threshold(const State& state, Field<std::uint8_t>& triggered);
void correct_density(State& state);
// The local scope (local_scope.cpp): keeps the solve cells within `margin`
// cells (a box) of a triggered one; then lists the particles a solve on them
// can move (those in the solve cells' bounding box grown by one cell).
void restrict_to_local_window(State& state);
const std::vector<std::uint32_t>& list_window_particles(State& state);
// After a local move: true when the moved particles stayed within one cell of
// their sorted cells (then the sort still holds); false: ask the full check.
bool window_particles_stay_near_their_cells(const State& state);
// Re-places the particles of solve cells above resample_above on a jittered
// sub-lattice of their cell, velocities from the grid; returns how many cells.
long resample_degenerate_cells(State& state);

void particles_to_grid(State& state);     // 3. transfer.cpp
void apply_gravity(State& state);         // 4. gravity.cpp
void apply_viscosity(State& state);       //    viscosity.cpp (optional, before pressure)
void project_pressure(State& state);      // 5. pressure.cpp
void extrapolate_velocity(State& state);  // 6. extrapolate.cpp
void grid_to_particles(State& state);     // 7. transfer.cpp
void advect_particles(State& state);      // 8. advect.cpp

// Largest |divergence| [1/s] of the current face velocities over the FLUID cells of the
// last step's projection (projected_cell_type; a diagnostic).
double max_fluid_divergence(const State& state);

// Stage 8's boundary rule, shared with the density correction: clamp into the
// domain, push out of obstacles. `velocity` (3 components, may be null) loses
// the component of every axis that was corrected.
void push_out_of_obstacles(const State& state, float position[3], float velocity[3]);
inline void keep_particle_inside(const State& state, float position[3], float velocity[3]) {
  for (int a = 0; a < 3; ++a) {
    const float x = position[a];
    const bool low = !(x >= state.inside_min[a]), high = x > state.inside_max[a];  // NaN counts as low
    if (!low && !high) continue;
    position[a] = low ? state.inside_min[a] : state.inside_max[a];
    if (velocity) velocity[a] = 0.0f;
  }
  if (!state.config.obstacles.empty()) push_out_of_obstacles(state, position, velocity);
}

}  // namespace flipcore
