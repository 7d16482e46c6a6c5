// The compiled component: ops/grid_sample.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/grid_sample.hpp>

namespace gatedrccb {
GATEDRCCB_GRID_SAMPLE_INSTANCES(template, float)
GATEDRCCB_GRID_SAMPLE_INSTANCES(template, double)
}  // namespace gatedrccb
