// The compiled component: ops/norm.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/norm.hpp>

namespace gatedrccb {
GATEDRCCB_NORM_INSTANCES(template, float)
GATEDRCCB_NORM_INSTANCES(template, double)
}  // namespace gatedrccb
