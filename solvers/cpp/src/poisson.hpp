#pragma once
// A 7-point SPD system on a box of cells (pressure and density correction) or of
// faces (implicit viscosity): (shift + open_i) x_i - sum_{coupled n} x_n = b_i,
// solved by MIC(0)/IC(0)-preconditioned CG with float64 vectors.
#include <cstdint>
#include <vector>

#include "flipcore/config.hpp"
#include "flipcore/grid.hpp"

namespace flipcore {

// Neighbour bits: 2*axis for the lower neighbour, 2*axis+1 for the upper one.
constexpr std::uint8_t neighbour_bit(int axis, int upper) { return std::uint8_t(1u << (2 * axis + upper)); }

struct PoissonWorkspace {
  Dims dims;
  double shift = 0.0;
  std::vector<std::uint8_t> open;     // neighbours that count on the diagonal
  std::vector<std::uint8_t> unknown;  // 1 where x is solved for
  std::vector<std::uint8_t> coupled;  // open neighbours that are unknowns
  std::vector<std::uint32_t> cells;   // unknown indices, ascending
  std::vector<double> diagonal, precon, x, b, r, z, s, q;

  // Sizes the arrays for `d` and clears open/unknown/b; keeps capacity.
  void reset(const Dims& d, double diagonal_shift);
  // After open/unknown/b are filled: couplings, diagonal, the unknown list.
  void finalize(int threads);
};

struct SolveResult {
  int iterations = 0;
  double residual = 0.0;  // ||b - A x|| / ||b||, recomputed from the final x
};

SolveResult solve_pcg(PoissonWorkspace& ws, const SolveSettings& settings, int threads);

}  // namespace flipcore
