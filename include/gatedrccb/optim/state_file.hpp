#pragma once
// An optimizer's state as a file, beside optim/ (io/ holds file formats of named tensors only and knows no
// optimizer). The functions keep their io:: names.
//
// save_optimizer_state(optimizer, path) / load_optimizer_state(optimizer, path): an optimizer's state_dict() (see
// optimizer.hpp) as a safetensors file: its tensors under their names ("state.0.exp_avg", ...), its scalars
// (hyper-parameters, step counts) in __metadata__ as "scalar.<name>" -> 17 significant digits ("%.17g", exact round trip),
// plus {"format": "gatedrccb-optimizer", "optimizer": "Adam"}. Loading checks the format, the optimizer's kind,
// every scalar's text and every tensor (through the optimizer's own load_state_dict) before changing anything.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "../io/safetensors.hpp"
#include "optimizer.hpp"

namespace gatedrccb::io {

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
