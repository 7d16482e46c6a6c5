// The compiled component: ops/unfold.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/unfold.hpp>

namespace gatedrccb {
GATEDRCCB_UNFOLD_INSTANCES(template, float)
GATEDRCCB_UNFOLD_INSTANCES(template, double)
}  // namespace gatedrccb
