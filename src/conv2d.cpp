// The compiled component: ops/conv2d.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/conv2d.hpp>

namespace gatedrccb {
GATEDRCCB_CONV2D_INSTANCES(template, float)
GATEDRCCB_CONV2D_INSTANCES(template, double)
}  // namespace gatedrccb
