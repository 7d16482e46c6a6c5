// The compiled component: ops/matmul.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/matmul.hpp>

namespace gatedrccb {
GATEDRCCB_MATMUL_INSTANCES(template, float)
GATEDRCCB_MATMUL_INSTANCES(template, double)
}  // namespace gatedrccb
