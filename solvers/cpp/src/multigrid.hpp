#pragma once
// A geometric multigrid V-cycle as the CG preconditioner (McAdams, Sifakis and
// Teran 2010, "A parallel multigrid Poisson solver for fluids simulation on
// large grids"): level 0 is the solve's own system on its compact unknowns;
// each coarser level halves the box (2x2x2 cells -> 1), labelled Dirichlet if
// any child is (air, or the pinned cell), else unknown if any child is, else
// inactive (solid, Neumann), with the 7-point operator rediscretised there.
// Smoothing: red-black Gauss-Seidel, red then black before the coarse
// correction and black then red after it (so the V-cycle is symmetric);
// restriction sums the eight children's residuals, times kRestrictScale;
// prolongation adds the coarse value to every child. Every step splits its
// cells between the threads with no cell written by two, so the result does
// not depend on the thread count.
#include <cstdint>
#include <vector>

#include "poisson.hpp"

namespace flipcore {

class SpinBarrier;

struct MultigridLevel {
  Dims dims;
  std::vector<std::uint8_t> type;  // kInactive, kUnknown, kDirichlet
  std::vector<double> diagonal, x, b, residual;
};

struct Multigrid {
  std::vector<MultigridLevel> levels;  // [0] holds only the box labels of the solve's system
  std::vector<std::uint32_t> colour[2];  // level-0 unknowns by parity of i + j + k
  std::vector<std::uint32_t> parent;     // level-0 unknown -> its level-1 cell
  std::vector<double> residual;          // level 0, compact, with the zero sentinel
  int used_levels = 0;

  // Labels and operators of every level for a finalized workspace (once per solve).
  void build(const PoissonWorkspace& ws);
  // z = M^-1 r (ws.r -> ws.z) on thread t of barrier.parts().
  void apply(PoissonWorkspace& ws, int t, SpinBarrier& barrier);
};

}  // namespace flipcore
