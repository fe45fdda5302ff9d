#pragma once
// Plain, engine-independent description of one scene: what the harness's validated
// case becomes on the C++ side. Every field mirrors a key of case schema v1
// (harness/flipbench/schema.py) and defaults to the schema's default; the
// binding reads it from the case's own sections (python/module.cpp), and a test
// checks that these defaults agree with the schema's.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace flipcore {

enum class Transfer { pic, flip, apic };
enum class Advection { euler, rk2 };
// mic0_blocks: MIC(0) on two fixed y bands (mic0.cpp), whose sweeps need no
// handover between threads.
enum class Preconditioner { mic0, ic0, none, mic0_blocks };
enum class DensityMode { off, always, adaptive };
enum class DensityScope { global, local };
enum class DensitySides { compress_only, two_sided };
enum class ViscosityMethod { explicit_, implicit };

using Vec3d = std::array<double, 3>;

struct SolidBox {
  Vec3d min{};
  Vec3d max{};
  bool no_slip = false;  // tangential velocity 0 on its faces too (docs/method.md "Boundaries")
};

struct SolveSettings {
  double tolerance = 1e-6;
  int max_iterations = 1000;
  Preconditioner preconditioner = Preconditioner::mic0;
  // Not a case key: a geometric multigrid V-cycle (src/multigrid.hpp) instead
  // of `preconditioner`; flipcore_bench --multigrid sets it for the pressure.
  bool multigrid = false;
};

struct DensityCorrectionSettings {
  DensityMode mode = DensityMode::adaptive;
  double alpha = 1.05;
  double beta = 0.0;
  DensityScope scope = DensityScope::global;
  int margin = 2;
  double max_error = 0.5;  // the clamp c of the per-cell density error [-]
  DensitySides sides = DensitySides::two_sided;
  bool resample = true;         // re-place the particles of cells above resample_above
  double resample_above = 2.0;  // rho/rho0 [-]
  int passes = 1;               // corrections per step, each from a fresh density estimate
  SolveSettings solve{};
};

struct Config {
  std::array<int, 3> cells{1, 1, 1};
  double h = 1.0;  // cubic cell size [m]
  std::vector<SolidBox> obstacles;
  std::array<bool, 3> no_slip_walls{false, false, false};  // per axis: its two domain walls are no-slip
  int particles_per_cell = 8;
  std::uint64_t seed = 1;  // the case seed (resampling's jitter)
  Vec3d gravity{0.0, -9.81, 0.0};
  double density = 1000.0;   // rest density rho0 [kg/m^3]
  double viscosity = 0.0;    // kinematic [m^2/s]
  bool gravity_on = true;
  bool pressure_on = true;
  bool density_correction_on = false;
  bool viscosity_on = false;
  Transfer transfer = Transfer::flip;
  double flip_ratio = 0.95;
  Advection advection = Advection::rk2;
  DensityCorrectionSettings density_correction{};
  SolveSettings pressure{};
  // pressure.warm_start: start each pressure CG from the previous step's
  // (float32) pressure, scaled to its best multiple (poisson.hpp,
  // docs/method.md stage 5); flipcore_bench --warm-pressure.
  bool pressure_warm_start = true;
  SolveSettings viscosity_solve{};
  ViscosityMethod viscosity_method = ViscosityMethod::implicit;
  double time_end = 1.0;
  double cfl = 1.0;
  double dt_max = 0.002;
  double dt_min = 1e-6;
  double output_every = 0.01;
};

// Throws std::invalid_argument with one sentence naming the first bad field.
void validate(const Config& config);

Transfer parse_transfer(const std::string& name);
Advection parse_advection(const std::string& name);
Preconditioner parse_preconditioner(const std::string& name);
DensityMode parse_density_mode(const std::string& name);
DensityScope parse_density_scope(const std::string& name);
DensitySides parse_density_sides(const std::string& name);
ViscosityMethod parse_viscosity_method(const std::string& name);

}  // namespace flipcore
