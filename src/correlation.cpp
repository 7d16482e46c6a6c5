// The compiled component: ops/correlation.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/correlation.hpp>

namespace gatedrccb {
GATEDRCCB_CORRELATION_INSTANCES(template, float)
GATEDRCCB_CORRELATION_INSTANCES(template, double)
}  // namespace gatedrccb
