#include "flipcore/version.hpp"
namespace flipcore {
// Bumped whenever results or speed change: report sweeps key their cached
// points (results and timings) on it.
const char* version() { return "0.2.1"; }
}
