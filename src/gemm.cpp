// The compiled component: ops/gemm.hpp's heavy specialisations, instantiated once for float and double
// (include/gatedrccb/core/instances.hpp).
#include <gatedrccb/ops/gemm.hpp>

namespace gatedrccb {
GATEDRCCB_GEMM_INSTANCES(template, float)
GATEDRCCB_GEMM_INSTANCES(template, double)
}  // namespace gatedrccb
