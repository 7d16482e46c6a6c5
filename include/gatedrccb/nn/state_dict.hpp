#pragma once
// Module weights as safetensors files, under PyTorch's state_dict names (module.state_dict(): parameters and
// buffers with dotted names), so a file written by torch's ecosystem (safetensors.torch.save_file(model.state_dict()))
// for a module with the same names loads as is, and ours load into PyTorch. The functions keep their io:: names
// (io::load_state_dict, io::save_state_dict); they live beside nn/ because they know modules, which io/ (file
// formats of named tensors only) must not.
//
// load_state_dict(module, path, strict = true): reads every tensor (converted to T; non-finite values are an
// error), then checks the names against module.state_dict(). A key of the module absent from the file is
// "missing", a key of the file absent from the module "unexpected", a key present in both with different shapes
// "mis-shaped". Mis-shaped keys always throw (as in PyTorch); with strict, missing and unexpected keys throw too.
// A tensor registered under several names (a shared submodule) is missing only when the file holds none of its
// names: a file with one alias loads, strict or not (a deliberate extension of PyTorch, which wants them all); a
// file holding several aliases of one tensor with different values is an error. The one error lists every problem,
// in PyTorch's words. Nothing is copied unless the whole check passes; then the values are copied INTO the module's
// registered tensors (the handles the layers hold stay the same) and each tensor's version is bumped (a graph
// recorded before refuses to backward through the old values).
// Returns the missing and unexpected keys (empty when strict).
// save_state_dict(module, path): module.state_dict() (every alias) as F32/F64 with metadata {"format": "pt"} (as
// safetensors.torch writes), atomically.
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "../core/autograd.hpp"
#include "../io/safetensors.hpp"
#include "module.hpp"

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
  dst.bump_version();
}

}  // namespace detail

// Loads a name -> tensor map (e.g. from load_safetensors) into the module; `source` names the origin in errors.
template <class T>
LoadStateDictResult load_state_dict(nn::Module<T>& module, const TensorMap<T>& tensors, bool strict = true,
                                    const std::string& source = "state dict") {
  const auto own = module.state_dict();
  auto find = [&](const std::string& key) -> const Tensor<T>* {
    for (auto& f : tensors)
      if (f.first == key) return &f.second;
    return nullptr;
  };
  LoadStateDictResult res;
  std::vector<std::string> misshaped, conflicts;
  // Per module tensor (aliases share one impl): the first alias the file holds, copied once.
  struct Target {
    const TensorImpl<T>* impl;
    Tensor<T> dst;
    const Tensor<T>* src;
    std::string key;
  };
  std::vector<Target> targets;
  auto target_of = [&](const Tensor<T>& t) -> Target* {
    for (auto& tg : targets)
      if (tg.impl == t.impl().get()) return &tg;
    return nullptr;
  };
  for (auto& kv : own) {
    if (!target_of(kv.second)) targets.push_back({kv.second.impl().get(), kv.second, nullptr, kv.first});
    Target& tg = *target_of(kv.second);
    const Tensor<T>* src = find(kv.first);
    if (!src) continue;
    if (!src->defined() || src->shape() != kv.second.shape()) {
      misshaped.push_back("size mismatch for " + kv.first + ": copying a param with shape " +
                          shape_str(src->defined() ? src->shape() : Shape{}) +
                          " from checkpoint, the shape in current model is " + shape_str(kv.second.shape()));
    } else if (!tg.src) {
      tg.src = src;
      tg.key = kv.first;
    } else if (tg.src->to_vector() != src->to_vector()) {
      conflicts.push_back("\"" + tg.key + "\" and \"" + kv.first +
                          "\" name one shared tensor but hold different values in the checkpoint");
    }
  }
  for (auto& kv : own) {
    const Target& tg = *target_of(kv.second);
    if (!tg.src && !find(kv.first)) res.missing_keys.push_back(kv.first);
  }
  for (auto& f : tensors) {
    bool known = false;
    for (auto& kv : own) known = known || kv.first == f.first;
    if (!known) res.unexpected_keys.push_back(f.first);
  }
  // An alias that is mis-shaped makes its tensor fail anyway; the others are missing only without any alias.
  const bool fail_keys = strict && (!res.missing_keys.empty() || !res.unexpected_keys.empty());
  if (fail_keys || !misshaped.empty() || !conflicts.empty()) {
    std::string msg = "Error(s) in loading state_dict for " + module.type_name() + ":";
    if (strict && !res.missing_keys.empty()) msg += "\n\tMissing key(s) in state_dict: " + detail::quoted_list(res.missing_keys) + ".";
    if (strict && !res.unexpected_keys.empty())
      msg += "\n\tUnexpected key(s) in state_dict: " + detail::quoted_list(res.unexpected_keys) + ".";
    for (auto& m : misshaped) msg += "\n\t" + m + ".";
    for (auto& c : conflicts) msg += "\n\t" + c + ".";
    fail("load_state_dict", "'", source, "': ", msg);
  }
  NoGradGuard ng;
  for (auto& tg : targets) {
    if (!tg.src) continue;
    const Tensor<T> s = tg.src->detached_contiguous();
    detail::copy_into(tg.dst, s);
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

}  // namespace gatedrccb::io
