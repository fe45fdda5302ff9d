#pragma once
// A 7-point SPD system on a box of cells (pressure and density correction) or of
// faces (implicit viscosity): (shift + open_i) x_i - sum_{coupled n} x_n = b_i,
// solved by MIC(0)/IC(0)-preconditioned CG (or with the multigrid V-cycle of
// multigrid.hpp) with float64 vectors. The caller fills open/unknown/b on the
// box; the solve runs on a compact list of the unknowns (ascending box index,
// so each box row's unknowns are contiguous). All threads run the whole solve
// in one parallel region; the triangular sweeps run rows of several planes
// interleaved and, with more threads, pipelined over bands of y rows
// (mic0.cpp), in an order that gives every unknown the inputs of the sweep in
// index order, so every result is bit-identical to it and to the one-thread
// solve.
#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "flipcore/config.hpp"
#include "flipcore/grid.hpp"

namespace flipcore {

// Neighbour bits: 2*axis for the lower neighbour, 2*axis+1 for the upper one.
constexpr std::uint8_t neighbour_bit(int axis, int upper) { return std::uint8_t(1u << (2 * axis + upper)); }

struct Multigrid;  // multigrid.hpp

// Which system a solve is: each keeps its own thread-count tuning.
enum class SolveKind { pressure = 0, density = 1, viscosity = 2 };

struct PoissonWorkspace {
  Dims dims;
  double shift = 0.0;
  // On the box, filled by the caller.
  std::vector<std::uint8_t> open;     // neighbours that count on the diagonal
  std::vector<std::uint8_t> unknown;  // 1 where x is solved for
  std::vector<double> b;              // right-hand side
  std::vector<double> x;              // solution on the box (0 off `cells`, also between solves)
  // Compact, built by finalize().
  std::vector<std::uint32_t> cells;       // box index of each unknown, ascending
  // Per box row (fixed y and z, row j + ny k), the unknowns before it; ny nz + 1
  // entries, so row r holds the unknowns [row_first[r], row_first[r + 1]).
  std::vector<std::uint32_t> row_first;
  std::vector<std::int32_t> compact;      // box index -> unknown index or -1
  // 6 per unknown: the coupled neighbour's unknown index, or m (= cells.size())
  // when not coupled. Every compact vector has a zero sentinel at index m, so
  // the sweeps and the matvec add it instead of branching.
  std::vector<std::int32_t> neighbours;
  // CG vectors (Chronopoulos-Gear, poisson.cpp): x, r, z = M^-1 r, w = A z,
  // the direction s and q = A s; w also holds the forward sweep's result.
  std::vector<double> diagonal, precon, xc, bc, r, z, s, q, w;
  // MIC(0) sweeps (mic0.cpp plan_sweeps): the split of the box's y rows
  // between the parts (threads), the unknowns per y row; the box rows (fixed y
  // and z) with unknowns as compact ranges [begin, end) (2 entries each), in
  // groups of mutually independent rows swept interleaved (group g: rows
  // [sweep_groups[g], sweep_groups[g + 1])), each part's first group; per-block
  // dot partials and each part's progress through the sweeps.
  std::vector<int> part_rows;
  std::vector<std::uint32_t> row_unknowns;
  std::vector<std::uint32_t> sweep_rows;
  std::vector<std::uint32_t> sweep_groups;
  std::vector<std::uint32_t> sweep_part_groups;
  // mic0_blocks: per z plane, the compact bounds of the band rows (mic0.cpp plan_blocks).
  std::vector<std::uint32_t> block_bounds;
  std::vector<double> partial[3];
  struct alignas(64) Progress {
    std::atomic<long> steps{0};
  };
  std::unique_ptr<Progress[]> progress;
  std::unique_ptr<Multigrid> multigrid;  // multigrid.hpp, created on first use
  int progress_parts = 0;
  // Per kind of solve (they differ in size and in how often they run):
  // measured cost (ns per iteration per unknown, moving average) on one thread
  // [0] and on all [1]. Each solve takes the cheaper, and every kProbeEvery-th
  // solve of its kind re-measures the other (on a shared machine a thread that
  // waits at a barrier for a descheduled partner can make the parallel solve
  // the slower one). Either gives the same bits.
  struct Tuning {
    double cost_ns[2] = {0.0, 0.0};
    long solves = 0;
  };
  Tuning tuning[3];  // indexed by SolveKind

  PoissonWorkspace();
  ~PoissonWorkspace();
  // Sizes the box arrays for `d`; clears open, unknown and x (x through the
  // last solve's unknowns, the only entries not 0), and leaves b, which
  // finalize reads on the unknowns only, to the caller; keeps capacity.
  void reset(const Dims& d, double diagonal_shift);
  // After open/unknown/b are filled: the unknown list, couplings, diagonal.
  void finalize(int threads);
  // Whether box neighbour `bit` of unknown n is coupled.
  bool coupled(std::size_t n, int axis, int upper) const {
    return std::size_t(neighbours[6 * n + 2 * axis + upper]) != cells.size();
  }
};

struct SolveResult {
  int iterations = 0;
  int threads = 1;        // the team the CG ran on (what its tuning recorded)
  bool warm = false;      // started from the guess
  double residual = 0.0;  // ||b - A x|| / ||b||, recomputed from the final x
};

// `guess`: box values of a starting x (nullptr: start from 0), scaled to its
// best multiple in the A-norm (poisson.cpp load_guess); either way the solve
// stops at the same ||r|| <= tolerance ||b||.
// Heap bytes the workspace holds (capacity): box and compact arrays, the
// sweep schedule and progress, the dot partials and the multigrid levels.
std::size_t memory_bytes(const PoissonWorkspace& ws);

SolveResult solve_pcg(PoissonWorkspace& ws, SolveKind kind, const SolveSettings& settings, int threads,
                      const float* guess = nullptr);

}  // namespace flipcore
