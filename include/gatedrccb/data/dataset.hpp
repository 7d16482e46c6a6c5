#pragma once
// A dataset: a fixed list of samples (one split of one layout), get(i) reads sample i from disk. Each layout has
// its implementation beside its reader (OwnDataset, Gated2DepthDataset, GatedStereoDataset); collate (collate.hpp)
// batches what get returns. get reads the files again on every call: nothing is cached, so a dataset is cheap to
// hold and safe to share between threads that only call get.
#include <cstdint>

#include "../core/error.hpp"
#include "sample.hpp"

namespace gatedrccb::data {

template <class T>
class Dataset {
 public:
  virtual ~Dataset() = default;
  virtual int64_t size() const = 0;
  // Sample i (0 <= i < size()); throws gatedrccb::Error "Dataset::get: ..." for an index out of range.
  Sample<T> get(int64_t i) const {
    if (i < 0 || i >= size()) fail("Dataset::get", "index ", i, " is out of range for ", size(), " samples");
    return read(i);
  }

 protected:
  virtual Sample<T> read(int64_t i) const = 0;
};

}  // namespace gatedrccb::data
