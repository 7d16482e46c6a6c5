#pragma once
// Module weights as safetensors files, under PyTorch's state_dict names (module.state_dict(): parameters and
// buffers with dotted names), so a file written by torch's ecosystem (safetensors.torch.save_file(model.state_dict()))
// for a module with the same names loads as is, and ours load into PyTorch.
//
// load_state_dict(module, path, strict = true): reads every tensor (converted to T; non-finite values are an
// error), then checks the names against module.state_dict(). A key of the module absent from the file is
// "missing", a key of the file absent from the module "unexpected", a key present in both with different shapes
// "mis-shaped". Mis-shaped keys always throw (as in PyTorch); with strict, missing and unexpected keys throw too.
// The one error lists all three kinds, in PyTorch's words. Nothing is copied unless the whole check passes; then the
// values are copied INTO the module's registered tensors (the handles the layers hold stay the same).
// Returns the missing and unexpected keys (empty when strict).
// save_state_dict(module, path): module.state_dict() as F32/F64 with metadata {"format": "pt"} (as
// safetensors.torch writes), atomically.
//
// save_optimizer_state(optimizer, path) / load_optimizer_state(optimizer, path): an optimizer's state_dict() (see
// optim/optimizer.hpp) as a safetensors file: its tensors under their names ("state.0.exp_avg", ...), its scalars
// (hyper-parameters, step counts) in __metadata__ as "scalar.<name>" -> 17 significant digits ("%.17g", exact round trip),
// plus {"format": "gatedrccb-optimizer", "optimizer": "Adam"}. Loading checks the format, the optimizer's kind,
// every scalar's text and every tensor (through the optimizer's own load_state_dict) before changing anything.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "../core/autograd.hpp"
#include "../nn/module.hpp"
#include "../optim/optimizer.hpp"
#include "safetensors.hpp"

namespace gatedrccb::io {

struct LoadStateDictResult {
  std::vector<std::string> missing_keys, unexpected_keys;
};

namespace detail {

inline std::string quoted_list(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", \"" : "\"") + v[i] + "\"";
  return s;
}

template <class T>
void copy_into(Tensor<T>& dst, const Tensor<T>& src) {
  const T* s = src.data();
  if (dst.is_contiguous()) {
    std::copy(s, s + src.numel(), dst.data());
  } else {
    T* d = dst.strided_data();
    gatedrccb::detail::for_each_offset(dst, [&](int64_t off, int64_t i) { d[off] = s[i]; });
  }
}

}  // namespace detail

// Loads a name -> tensor map (e.g. from load_safetensors) into the module; `source` names the origin in errors.
template <class T>
LoadStateDictResult load_state_dict(nn::Module<T>& module, const TensorMap<T>& tensors, bool strict = true,
                                    const std::string& source = "state dict") {
  auto own = module.state_dict();
  LoadStateDictResult res;
  std::vector<std::string> misshaped;
  std::vector<std::pair<Tensor<T>*, const Tensor<T>*>> copies;
  for (auto& kv : own) {
    const Tensor<T>* src = nullptr;
    for (auto& f : tensors)
      if (f.first == kv.first) {
        src = &f.second;
        break;
      }
    if (!src) {
      res.missing_keys.push_back(kv.first);
    } else if (!src->defined() || src->shape() != kv.second.shape()) {
      misshaped.push_back("size mismatch for " + kv.first + ": copying a param with shape " +
                          shape_str(src->defined() ? src->shape() : Shape{}) +
                          " from checkpoint, the shape in current model is " + shape_str(kv.second.shape()));
    } else {
      copies.emplace_back(&kv.second, src);
    }
  }
  for (auto& f : tensors) {
    bool known = false;
    for (auto& kv : own) known = known || kv.first == f.first;
    if (!known) res.unexpected_keys.push_back(f.first);
  }
  const bool fail_keys = strict && (!res.missing_keys.empty() || !res.unexpected_keys.empty());
  if (fail_keys || !misshaped.empty()) {
    std::string msg = "Error(s) in loading state_dict for " + module.type_name() + ":";
    if (strict && !res.missing_keys.empty()) msg += "\n\tMissing key(s) in state_dict: " + detail::quoted_list(res.missing_keys) + ".";
    if (strict && !res.unexpected_keys.empty())
      msg += "\n\tUnexpected key(s) in state_dict: " + detail::quoted_list(res.unexpected_keys) + ".";
    for (auto& m : misshaped) msg += "\n\t" + m + ".";
    fail("load_state_dict", "'", source, "': ", msg);
  }
  NoGradGuard ng;
  for (auto& c : copies) {
    const Tensor<T> s = c.second->detached_contiguous();
    detail::copy_into(*c.first, s);
  }
  return res;
}

template <class T>
LoadStateDictResult load_state_dict(nn::Module<T>& module, const std::string& path, bool strict = true) {
  const auto tensors = load_safetensors<T>(path, /*allow_nonfinite=*/false);
  return load_state_dict(module, tensors, strict, path);
}

template <class T>
void save_state_dict(const nn::Module<T>& module, const std::string& path) {
  save_safetensors<T>(path, module.state_dict(), {{"format", "pt"}});
}

// Modules are held by shared_ptr: accept them directly.
template <class M, class = std::enable_if_t<std::is_base_of_v<nn::Module<typename M::value_type>, M>>>
LoadStateDictResult load_state_dict(const std::shared_ptr<M>& module, const std::string& path, bool strict = true) {
  check(bool(module), "load_state_dict", "'", path, "': the module is null");
  return load_state_dict<typename M::value_type>(*module, path, strict);
}
template <class M, class = std::enable_if_t<std::is_base_of_v<nn::Module<typename M::value_type>, M>>>
void save_state_dict(const std::shared_ptr<M>& module, const std::string& path) {
  check(bool(module), "save_state_dict", "'", path, "': the module is null");
  save_state_dict<typename M::value_type>(*module, path);
}

template <class T>
void save_optimizer_state(const optim::Optimizer<T>& optimizer, const std::string& path) {
  const optim::OptimizerState<T> st = optimizer.state_dict();
  Metadata meta = {{"format", "gatedrccb-optimizer"}, {"optimizer", optimizer.name()}};
  for (auto& kv : st.scalars) {
    char buf[40];
    std::snprintf(buf, sizeof(buf), "%.17g", kv.second);
    meta.emplace_back("scalar." + kv.first, buf);
  }
  save_safetensors<T>(path, st.tensors, meta);
}

template <class T>
void load_optimizer_state(optim::Optimizer<T>& optimizer, const std::string& path) {
  const char* op = "load_optimizer_state";
  auto content = read_safetensors<T>(path, /*allow_nonfinite=*/false);
  optim::OptimizerState<T> st;
  st.tensors = std::move(content.tensors);
  bool format_ok = false, kind_ok = false;
  for (auto& kv : content.metadata) {
    if (kv.first == "format") {
      format_ok = kv.second == "gatedrccb-optimizer";
    } else if (kv.first == "optimizer") {
      kind_ok = kv.second == optimizer.name();
      if (!kind_ok)
        detail::file_fail(op, path, "holds the state of a ", kv.second, " optimizer, not ", optimizer.name());
    } else if (kv.first.rfind("scalar.", 0) == 0) {
      const char* b = kv.second.c_str();
      char* e = nullptr;
      const double v = std::strtod(b, &e);
      if (kv.second.empty() || e != b + kv.second.size() || !std::isfinite(v))
        detail::file_fail(op, path, "scalar '", kv.first.substr(7), "' is not a finite number ('", kv.second, "')");
      st.scalars.emplace_back(kv.first.substr(7), v);
    }
  }
  if (!format_ok) detail::file_fail(op, path, "not an optimizer state (metadata format is not gatedrccb-optimizer)");
  if (!kind_ok) detail::file_fail(op, path, "the metadata does not name the optimizer");
  try {
    optimizer.load_state_dict(st);
  } catch (const Error& e) {
    detail::file_fail(op, path, e.what());
  }
}

}  // namespace gatedrccb::io
