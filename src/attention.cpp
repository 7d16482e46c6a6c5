// The compiled component: ops/attention.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/attention.hpp>

namespace gatedrccb {
GATEDRCCB_ATTENTION_INSTANCES(template, float)
GATEDRCCB_ATTENTION_INSTANCES(template, double)
}  // namespace gatedrccb
