// The compiled component: ops/pool.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/pool.hpp>

namespace gatedrccb {
GATEDRCCB_POOL_INSTANCES(template, float)
GATEDRCCB_POOL_INSTANCES(template, double)
}  // namespace gatedrccb
