// The compiled component: ops/interpolate.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/interpolate.hpp>

namespace gatedrccb {
GATEDRCCB_INTERPOLATE_INSTANCES(template, float)
GATEDRCCB_INTERPOLATE_INSTANCES(template, double)
}  // namespace gatedrccb
