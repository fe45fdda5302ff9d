#include "flipcore/config.hpp"

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace flipcore {
namespace {

[[noreturn]] void bad(const std::string& message) { throw std::invalid_argument(message); }

void require_positive(double value, const char* field) {
  if (!(value > 0.0) || !std::isfinite(value)) bad(std::string(field) + " must be a positive finite number");
}

void require_finite(double value, const char* field) {
  if (!std::isfinite(value)) bad(std::string(field) + " must be finite");
}

void validate_solve(const SolveSettings& s, const char* name) {
  if (!(s.tolerance > 0.0 && s.tolerance < 1.0)) bad(std::string(name) + ".tolerance must lie in (0, 1)");
  if (s.max_iterations < 1) bad(std::string(name) + ".max_iterations must be at least 1");
}

}  // namespace

void validate(const Config& c) {
  for (int a = 0; a < 3; ++a)
    if (c.cells[a] < 1 || c.cells[a] > 4096) bad("cells must lie in [1, 4096] along every axis");
  if (double(c.cells[0]) * c.cells[1] * c.cells[2] >= 4.0e9) bad("the grid has too many cells");
  // Batched stencils index faces as int32 (stencil_batch.hpp): every face
  // component, e.g. (nx + 1) ny nz, must have fewer than 2^31 faces.
  for (int a = 0; a < 3; ++a) {
    std::int64_t faces = 1;
    for (int b = 0; b < 3; ++b) faces *= std::int64_t(c.cells[b]) + (b == a ? 1 : 0);
    if (faces >= (std::int64_t(1) << 31))
      bad("the grid has too many faces: (nx+1) ny nz, nx (ny+1) nz and nx ny (nz+1) must each be below 2^31");
  }
  require_positive(c.h, "h");
  if (c.particles_per_cell < 1) bad("particles_per_cell must be at least 1");
  for (double g : c.gravity) require_finite(g, "gravity");
  require_positive(c.density, "density");
  if (!(c.viscosity >= 0.0) || !std::isfinite(c.viscosity)) bad("viscosity must be finite and >= 0");
  if (!(c.flip_ratio >= 0.0 && c.flip_ratio <= 1.0)) bad("flip_ratio must lie in [0, 1]");
  require_positive(c.cfl, "cfl");
  require_positive(c.dt_max, "dt_max");
  require_positive(c.dt_min, "dt_min");
  if (c.dt_min > c.dt_max) bad("dt_min must not exceed dt_max");
  require_positive(c.output_every, "output_every");
  if (!(c.time_end >= 0.0) || !std::isfinite(c.time_end)) bad("time_end must be finite and >= 0");
  validate_solve(c.pressure, "pressure");
  validate_solve(c.viscosity_solve, "viscosity_solver");
  validate_solve(c.density_correction.solve, "density_correction");
  if (c.density_correction.margin < 0) bad("density_correction.margin must be >= 0");
  if (c.density_correction.passes < 1) bad("density_correction.passes must be >= 1");
  require_positive(c.density_correction.alpha, "density_correction.alpha");
  if (!(c.density_correction.beta >= 0.0)) bad("density_correction.beta must be >= 0");
  require_positive(c.density_correction.max_error, "density_correction.max_error");
  if (c.density_correction.resample && !(c.density_correction.resample_above > 1.0))
    bad("density_correction.resample_above must exceed 1");
  for (const SolidBox& box : c.obstacles)
    for (int a = 0; a < 3; ++a) {
      require_finite(box.min[a], "obstacle min");
      require_finite(box.max[a], "obstacle max");
      if (!(box.max[a] > box.min[a])) bad("every obstacle needs max > min on each axis");
    }
}

#define FLIPCORE_PARSE(Type, fn, ...)                                                     \
  Type fn(const std::string& name) {                                                     \
    struct Entry { const char* text; Type value; };                                      \
    static const Entry entries[] = {__VA_ARGS__};                                        \
    std::string allowed;                                                                 \
    for (const Entry& e : entries) {                                                     \
      if (name == e.text) return e.value;                                                \
      allowed += (allowed.empty() ? "" : ", ") + std::string(e.text);                    \
    }                                                                                    \
    bad("unknown " #Type " '" + name + "' (allowed: " + allowed + ")");                  \
  }

FLIPCORE_PARSE(Transfer, parse_transfer, {"pic", Transfer::pic}, {"flip", Transfer::flip},
               {"apic", Transfer::apic})
FLIPCORE_PARSE(Advection, parse_advection, {"euler", Advection::euler}, {"rk2", Advection::rk2})
FLIPCORE_PARSE(Preconditioner, parse_preconditioner, {"mic0", Preconditioner::mic0},
               {"ic0", Preconditioner::ic0}, {"none", Preconditioner::none},
               {"mic0_blocks", Preconditioner::mic0_blocks})
FLIPCORE_PARSE(DensityMode, parse_density_mode, {"off", DensityMode::off},
               {"always", DensityMode::always}, {"adaptive", DensityMode::adaptive})
FLIPCORE_PARSE(DensityScope, parse_density_scope, {"global", DensityScope::global},
               {"local", DensityScope::local})
FLIPCORE_PARSE(DensitySides, parse_density_sides, {"compress_only", DensitySides::compress_only},
               {"two_sided", DensitySides::two_sided})
FLIPCORE_PARSE(ViscosityMethod, parse_viscosity_method, {"explicit", ViscosityMethod::explicit_},
               {"implicit", ViscosityMethod::implicit})
#undef FLIPCORE_PARSE

}  // namespace flipcore
