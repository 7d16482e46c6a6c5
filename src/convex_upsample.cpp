// The compiled component: ops/convex_upsample.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/convex_upsample.hpp>

namespace gatedrccb {
GATEDRCCB_CONVEX_UPSAMPLE_INSTANCES(template, float)
GATEDRCCB_CONVEX_UPSAMPLE_INSTANCES(template, double)
}  // namespace gatedrccb
