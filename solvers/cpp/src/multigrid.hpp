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

// One level on its compact unknowns (ascending box index), as the solve's own
// system (poisson.hpp): 6 neighbour indices per unknown, the unknown count
// where there is none, and every vector with a zero sentinel there.
struct MultigridLevel {
  Dims dims;
  std::vector<std::uint8_t> type;          // box labels: kInactive, kUnknown, kDirichlet
  std::vector<std::int32_t> compact;       // box index -> unknown index (the sentinel elsewhere)
  std::vector<std::uint32_t> cells;        // unknown -> box index
  std::vector<std::int32_t> neighbours;
  std::vector<std::uint32_t> colour[2];    // unknowns by parity of i + j + k
  std::vector<std::int32_t> parent;        // unknown -> unknown of the next coarser level (or its sentinel)
  std::vector<double> diagonal, x, b, residual;
};

struct Multigrid {
  // [0] is the solve's system (its cells, neighbours, diagonal, r and z live in
  // the workspace; here its labels, colours, parents and residual).
  std::vector<MultigridLevel> levels;
  int used_levels = 0;

  // Labels and operators of every level for a finalized workspace (once per solve).
  void build(const PoissonWorkspace& ws);
  // z = M^-1 r (ws.r -> ws.z) on thread t of barrier.parts().
  void apply(PoissonWorkspace& ws, int t, SpinBarrier& barrier);
};

}  // namespace flipcore
