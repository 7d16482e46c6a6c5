// The compiled component: ops/softmax.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/softmax.hpp>

namespace gatedrccb {
GATEDRCCB_SOFTMAX_INSTANCES(template, float)
GATEDRCCB_SOFTMAX_INSTANCES(template, double)
}  // namespace gatedrccb
