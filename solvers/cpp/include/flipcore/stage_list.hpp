#pragma once
// The stages of one step by their number in docs/method.md, with the names the
// harness uses (harness/flipbench/vocabulary.py STAGE_TABLE; a test checks they
// agree). Solver::step() (solver.cpp) runs 3-8, then 1 and 2, each timed.
#include <cstring>

namespace flipcore {

enum class Stage : int {
  density_estimate = 0,
  density_correction,
  p2g,
  forces,
  viscosity,  // optional: between forces and pressure when the viscosity effect is on
  pressure,
  extrapolate,
  g2p,
  advect,
  count
};
constexpr int kStageCount = static_cast<int>(Stage::count);

inline constexpr const char* kStageNames[kStageCount] = {
    "density_estimate", "density_correction", "p2g", "forces", "viscosity",
    "pressure",         "extrapolate",        "g2p", "advect"};

inline const char* stage_name(Stage stage) {
  const int n = static_cast<int>(stage);
  return (n >= 0 && n < kStageCount) ? kStageNames[n] : "unknown";
}

// Returns Stage::count when `name` is not a stage.
inline Stage stage_from_name(const char* name) {
  for (int n = 0; n < kStageCount; ++n)
    if (std::strcmp(name, kStageNames[n]) == 0) return static_cast<Stage>(n);
  return Stage::count;
}

}  // namespace flipcore
