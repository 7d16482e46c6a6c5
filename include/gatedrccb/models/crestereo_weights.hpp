#pragma once
// load_crestereo_weights(model, path): loads a safetensors file holding the PyTorch port's CREStereo state_dict
// (F32, F16 or BF16; no metadata needed; scripts/pth_to_safetensors.py converts the port's .pth) into `model`.
// Before loading, the file's names and shapes are compared with the model's: a file of another model is refused
// with a message that says what it looks like (another network, a CREStereo of another configuration, names with a
// "module." prefix); otherwise load_state_dict's strict check lists every missing, unexpected or mis-shaped tensor.
// Every error names the file.
#include <algorithm>
#include <string>

#include "../io/safetensors.hpp"
#include "../nn/state_dict.hpp"
#include "crestereo.hpp"

namespace gatedrccb {
namespace models {

template <class T>
void load_crestereo_weights(CREStereo<T>& model, const std::string& path) {
  const char* op = "load_crestereo_weights";
  io::TensorMap<T> file = io::load_safetensors<T>(path, /*allow_nonfinite=*/false);
  const auto mine = model.state_dict();
  int64_t same_name = 0, same_shape = 0, prefixed = 0;
  for (const auto& kv : file) {
    if (kv.first.rfind("module.", 0) == 0) ++prefixed;
    for (const auto& m : mine)
      if (m.first == kv.first) {
        ++same_name;
        if (m.second.shape() == kv.second.shape()) ++same_shape;
        break;
      }
  }
  const int64_t n = int64_t(file.size()), want = int64_t(mine.size());
  if (prefixed > 0 && prefixed == n)
    fail(op, path, ": every name starts with 'module.' (a DataParallel checkpoint); convert it with "
         "scripts/pth_to_safetensors.py, which strips the prefix");
  if (same_name * 2 < want) {
    std::string first;
    for (size_t i = 0; i < std::min<size_t>(file.size(), 3); ++i) first += (i ? ", '" : "'") + file[i].first + "'";
    fail(op, path, ": not a CREStereo state_dict: only ", same_name, " of its ", n, " tensor names are CREStereo's ",
         want, " (it starts with ", first.empty() ? std::string("nothing") : first, ")");
  }
  if (same_shape < same_name) {
    auto find = [&](const std::string& name) -> Shape {
      for (const auto& kv : file)
        if (kv.first == name) return kv.second.shape();
      return {};
    };
    fail(op, path, ": a CREStereo state_dict of another configuration: ", same_name - same_shape, " of ", same_name,
         " common tensors differ in shape (fnet.conv2.weight is ", find("fnet.conv2.weight"), ", this model's ",
         model.fnet->conv2->weight.shape(), "); build the model with the matching CREStereoConfig");
  }
  io::load_state_dict(model, file, /*strict=*/true, path);
}

}  // namespace models
}  // namespace gatedrccb
