#include "flipcore/version.hpp"
namespace flipcore {
const char* version() { return "0.2.1"; }
}
