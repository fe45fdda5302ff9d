#pragma once
// Particles as structure of arrays. Each vector quantity is one block of 3N
// floats (all x, then all y, then all z), so Python sees an (N, 3) view with
// strides (1, N) without a copy.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace flipcore {

struct Particles {
  std::size_t count = 0;
  std::vector<float> position;   // 3N: x block, y block, z block [m]
  std::vector<float> velocity;   // 3N [m/s]
  std::vector<std::uint32_t> id; // N: input row of each stored particle
  std::vector<float> affine;     // 9N, APIC only: C[a][b] block at (3a+b)*N [1/s]

  float* pos(int axis) { return position.data() + axis * count; }
  const float* pos(int axis) const { return position.data() + axis * count; }
  float* vel(int axis) { return velocity.data() + axis * count; }
  const float* vel(int axis) const { return velocity.data() + axis * count; }
  float* c(int a, int b) { return affine.data() + (3 * a + b) * count; }
  const float* c(int a, int b) const { return affine.data() + (3 * a + b) * count; }
};

}  // namespace flipcore
