#pragma once
// NamedTensors<T>: an ordered name -> tensor list (registration or file order, names unique by convention), the type
// of nn::Module::state_dict() / named_parameters(), of an optimizer state's tensors and of io::TensorMap, so one can
// be passed to the other without conversion. A vector, not a map: PyTorch's state_dict order is part of the format.
#include <string>
#include <utility>
#include <vector>

#include "tensor.hpp"

namespace gatedrccb {

template <class T>
using NamedTensors = std::vector<std::pair<std::string, Tensor<T>>>;

}  // namespace gatedrccb
