#pragma once
// Everything one simulation holds between stages. Stage functions (stages.hpp)
// read and write it; Solver (solver.hpp) owns it and runs the stages in order.
#include <array>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "flipcore/config.hpp"
#include "flipcore/grid.hpp"
#include "flipcore/particles.hpp"
#include "flipcore/stats.hpp"

namespace flipcore {

// Face flags (per face array): a solid face carries velocity 0; a fluid-adjacent
// face is non-solid with a FLUID cell on at least one side (docs/method.md).
enum FaceFlag : std::uint8_t { kFaceSolid = 1, kFaceFluidAdjacent = 2 };

// P2G accumulators, float64 as the method asks for weight sums.
struct FaceAccumulator {
  double weight;
  double weighted_velocity;
};

// Particles ordered by cell so that P2G and the density splat can scatter in
// parallel without atomics: the grid is cut into slabs of `slab_thickness` cells
// along `slab_axis`; slabs of one parity never touch the same node.
struct CellSort {
  int slab_axis = 2;
  std::array<int, 3> key_axes{0, 1, 2};  // fastest .. slowest (the slab axis)
  int slab_thickness = 4;
  int slab_count = 1;
  bool valid = false;  // particles still lie within one cell of the slabs they were sorted into
  std::vector<std::uint32_t> key;
  std::vector<std::uint32_t> source;        // per sorted row, the row it came from
  std::vector<std::uint32_t> bucket_start;  // per key, plus one end entry
  std::vector<std::uint32_t> histogram;     // chunks x keys
  std::vector<float> scratch;               // N floats for permuting blocks
  double max_speed = 0.0;  // the largest particle speed when last sorted [m/s] (NaN if any is)
  bool max_speed_current = false;  // no velocity changed since (resampling changes some)
};

struct PoissonWorkspace;  // poisson.hpp

// Buffers of the density-correction stage, allocated only when the case lists it.
struct DensityCorrectionBuffers {
  Field<std::uint8_t> solve_cell;
  Field<std::uint8_t> triggered;
  FaceFields displacement;  // face gradient of q [m]
  // Local scope (local_scope.cpp): dilation buffers and the particles it may move.
  std::array<Field<std::uint8_t>, 3> window_scratch;
  std::vector<std::uint32_t> window_particles;
  // Resampling (resample.cpp): a cell's rows and its sub-cells in random order,
  // reserved at the start for a cell holding every particle (8 B per particle),
  // so that no step allocates however dense a cell becomes.
  std::vector<std::uint32_t> resample_rows;
  std::vector<std::uint32_t> resample_order;
};

struct State {
  Config config;
  Dims cells;
  double h = 1.0;
  float inv_h = 1.0f;
  std::array<double, 3> extent{};  // domain size [m]
  // Particles keep half a particle spacing from walls and obstacle faces:
  // wall_margin = h / (2 cbrt(particles_per_cell)) [m]; stage 8's clamp range
  // per axis is [wall_margin, L - wall_margin], as float.
  double wall_margin = 0.0;
  std::array<float, 3> inside_min{}, inside_max{};
  int threads = 1;

  Particles particles;
  CellSort sort;

  Field<std::uint8_t> obstacle_cell;  // centre inside an obstacle box (static)
  // No-slip obstacles only (walls.hpp): cells inside a no-slip box, and per
  // component the solid faces between two of them, which hold ghost velocities.
  Field<std::uint8_t> no_slip_cell;
  std::array<Field<std::uint8_t>, 3> ghost_face;
  bool has_obstacle_ghosts = false;
  Field<std::uint8_t> cell_type;
  // The cell types the last step's stages 3-7 used (the `cell_type` view; the
  // step's closing stage 1 overwrites cell_type for the next step).
  Field<std::uint8_t> projected_cell_type;
  Field<std::int32_t> particle_count;  // N_i
  Field<double> weight_sum;            // density splat accumulator
  Field<float> density;                // rho_i / rho0
  Field<float> ghost_density;          // what the solids around a cell add to rho_i / rho0 (static)
  bool classified = false;             // the estimate is of the particles the next step starts from

  FaceFields velocity;
  // rk2 only: the grid velocity G2P sampled at each particle, which is also the
  // first rk2 stage (same grid, same positions); valid until particles move.
  std::vector<float> grid_velocity_at_particle;  // 3N
  bool grid_velocity_at_particle_valid = false;
  FaceFields velocity_old;  // FLIP only
  // FLIP only: per face the pair {u, u - flip_ratio * u_old} (2 floats, face
  // index 2f), so G2P reads both with one stencil and one load per node.
  std::array<std::vector<float>, 3> flip_pairs;
  std::array<std::vector<FaceAccumulator>, 3> accumulator;
  std::array<Field<std::uint8_t>, 3> face_flags;
  Field<float> pressure;

  std::unique_ptr<DensityCorrectionBuffers> dc;
  // Viscosity (viscosity.cpp) scratch, reused across steps: per unknown face the
  // ghosts it sees (no-slip walls/obstacles), and the explicit sub-step's next u.
  std::vector<std::uint8_t> viscosity_ghosts;
  std::vector<float> viscosity_next;
  std::shared_ptr<PoissonWorkspace> poisson;  // pressure, density correction, viscosity
  std::array<Field<std::uint8_t>, 3> face_valid;

  double time = 0.0;
  long step = 0;
  double dt = 0.0;  // of the current (or last) step
  StepStats stats;
};

// Builds the state: grid, static solid flags, particles (positions/velocities
// given as N rows of x, y, z). Throws std::invalid_argument on bad input.
void initialize_state(State& state, const Config& config, const float* positions,
                      const float* velocities, std::size_t count, int threads);

}  // namespace flipcore
