#include <nanobind/nanobind.h>
#include "flipcore/version.hpp"
namespace nb = nanobind;
NB_MODULE(_core, m) {
  m.def("version", &flipcore::version);
}
