#pragma once
// Batching: N samples -> one Sample whose every defined field is the N samples' field stacked along a new first
// dimension (C×H×W -> N×C×H×W, a scalar -> N), and whose ids are the samples' ids in order. A field undefined in
// every sample stays undefined; defined in some but not all, or of different shapes, is an error naming the field,
// the samples and the shapes (gatedrccb::Error "collate: ..."), found before anything is copied.
#include <algorithm>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "sample.hpp"

namespace gatedrccb::data {

template <class T>
Sample<T> collate(const std::vector<Sample<T>>& batch) {
  const char* op = "collate";
  if (batch.empty()) fail(op, "no samples to batch");
  const int64_t n = int64_t(batch.size());
  auto who = [&](size_t i) {
    const std::string s = "sample " + std::to_string(i);
    return batch[i].ids.empty() ? s : s + " (" + batch[i].ids[0] + ")";
  };
  for_each_field<T>([&](const char* name, Tensor<T> Sample<T>::*m) {
    const Tensor<T>& first = batch[0].*m;
    for (size_t i = 1; i < batch.size(); ++i) {
      const Tensor<T>& t = batch[i].*m;
      if (t.defined() != first.defined())
        fail(op, "field ", name, " is defined in ", who(first.defined() ? 0 : i), " but not in ",
             who(first.defined() ? i : 0));
      if (t.defined() && t.shape() != first.shape())
        fail(op, "field ", name, ": ", who(i), " is ", t.shape(), " but ", who(0), " is ", first.shape());
    }
  });
  Sample<T> out;
  for (const Sample<T>& s : batch) out.ids.insert(out.ids.end(), s.ids.begin(), s.ids.end());
  for_each_field<T>([&](const char*, Tensor<T> Sample<T>::*m) {
    const Tensor<T>& first = batch[0].*m;
    if (!first.defined()) return;
    Shape shape = first.shape();
    shape.insert(shape.begin(), n);
    Tensor<T> stacked = Tensor<T>::empty(shape);
    const int64_t per = first.numel();
    for (int64_t i = 0; i < n; ++i) {
      const Tensor<T> c = (batch[size_t(i)].*m).contiguous();
      std::copy(c.data(), c.data() + per, stacked.data() + i * per);
    }
    out.*m = stacked;
  });
  return out;
}

}  // namespace gatedrccb::data
