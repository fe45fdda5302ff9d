#pragma once
// Helpers shared by several stage files; not part of the library interface.
#include <vector>

#include "flipcore/state.hpp"
#include "poisson.hpp"

namespace flipcore {

PoissonWorkspace& poisson_workspace(State& s);
// Neighbour bits of the cell's non-solid faces.
std::uint8_t open_neighbours(const State& s, int i, int j, int k);
// target -= factor * (q_upper - q_lower) / h on every non-solid face.
void subtract_cell_gradient(State& s, const std::vector<double>& q, double factor, FaceFields& target);

}  // namespace flipcore
