#pragma once
// Tensor<T>: a cheap-to-copy handle (shared_ptr) to shape + element strides + offset over a shared, 64-byte-aligned
// Storage. Dense, row-major (last index fastest), NCHW for images; 0-dim tensors (shape {}) hold one element.
// Views (reshape of contiguous data, permute, narrow, expand, ...) share the storage; contiguous() copies only when
// the layout is not already row-major and packed. Autograd state lives in a separate Meta object so that a graph
// node can refer to its inputs' gradients without keeping their data alive (see autograd.hpp).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <ostream>
#include <vector>

#include "error.hpp"
#include "generator.hpp"
#include "parallel.hpp"
#include "shape.hpp"
#include "storage.hpp"

namespace gatedrccb {

template <class T>
class Tensor;

namespace autograd {
template <class T>
struct Node;
template <class T>
struct Meta;
}  // namespace autograd

template <class T>
struct TensorImpl {
  std::shared_ptr<Storage<T>> storage;
  Shape shape, strides;
  int64_t offset = 0;
  int64_t numel = 1;
  bool contiguous = true;
  std::shared_ptr<autograd::Meta<T>> meta;  // null until requires_grad_ or an op records a node

  void refresh() {
    numel = shape_numel(shape);
    contiguous = true;
    if (numel == 0) return;  // an empty tensor has no layout to get wrong (contiguous_strides skips zero dims)
    int64_t acc = 1;
    for (size_t i = shape.size(); i-- > 0;) {
      if (shape[i] == 1) continue;  // the stride of a size-1 dim never matters
      if (strides[i] != acc) {
        contiguous = false;
        break;
      }
      acc *= shape[i];
    }
  }
};

template <class T>
class Tensor {
  static_assert(std::is_same_v<T, float> || std::is_same_v<T, double>, "Tensor<T>: T must be float or double");

 public:
  using value_type = T;

  Tensor() = default;

  // ---- factories --------------------------------------------------------------------------------------------
  // Uninitialised contents (every op that creates a result writes all of it).
  static Tensor empty(const Shape& shape) {
    for (auto d : shape) check(d >= 0, "Tensor::empty", "negative size in shape ", shape);
    Tensor t;
    t.impl_ = std::make_shared<TensorImpl<T>>();
    t.impl_->storage = std::make_shared<Storage<T>>(shape_numel(shape));
    t.impl_->shape = shape;
    t.impl_->strides = contiguous_strides(shape);
    t.impl_->refresh();
#ifdef GATEDRCCB_POISON_EMPTY
    // Test builds: NaN in every fresh buffer, so a kernel that leaves an element unwritten is caught.
    std::fill_n(t.impl_->storage->data(), t.impl_->numel, std::numeric_limits<T>::quiet_NaN());
#endif
    return t;
  }
  static Tensor full(const Shape& shape, type_identity_t<T> value) {
    Tensor t = empty(shape);
    std::fill_n(t.impl_->storage->data(), t.numel(), value);
    return t;
  }
  static Tensor zeros(const Shape& shape) { return full(shape, T(0)); }
  static Tensor ones(const Shape& shape) { return full(shape, T(1)); }
  static Tensor scalar(type_identity_t<T> value) { return full({}, value); }
  static Tensor from_vector(const Shape& shape, const std::vector<T>& values) {
    const int64_t n = shape_numel(shape);
    if (int64_t(values.size()) != n)
      fail("from_vector", "shape ", shape, " needs ", n, " values, got ", values.size());
    Tensor t = empty(shape);
    std::copy(values.begin(), values.end(), t.impl_->storage->data());
    return t;
  }
  static Tensor rand(const Shape& shape, Generator& gen) {
    Tensor t = empty(shape);
    gen.fill_uniform<T>(t.impl_->storage->data(), t.numel());
    return t;
  }
  static Tensor randn(const Shape& shape, Generator& gen) {
    Tensor t = empty(shape);
    gen.fill_normal<T>(t.impl_->storage->data(), t.numel());
    return t;
  }
  static Tensor zeros_like(const Tensor& o) { return zeros(o.shape()); }
  static Tensor empty_like(const Tensor& o) { return empty(o.shape()); }

  // A view on `base`'s storage with its own shape, strides and offset (ops build views with it; no autograd).
  static Tensor make_view(const Tensor& base, Shape shape, Shape strides, int64_t offset) {
    Tensor t;
    t.impl_ = std::make_shared<TensorImpl<T>>();
    t.impl_->storage = base.impl_->storage;
    t.impl_->shape = std::move(shape);
    t.impl_->strides = std::move(strides);
    t.impl_->offset = offset;
    t.impl_->refresh();
    return t;
  }

  // ---- queries ----------------------------------------------------------------------------------------------
  bool defined() const { return impl_ != nullptr; }
  const Shape& shape() const { return req("shape").shape; }
  const Shape& strides() const { return req("strides").strides; }
  int64_t offset() const { return req("offset").offset; }
  int64_t dim() const { return int64_t(req("dim").shape.size()); }
  int64_t size(int64_t d) const {
    const auto& s = req("size").shape;
    return s.empty() ? 1 : s[size_t(wrap_dim(d, int64_t(s.size()), "size", s))];
  }
  int64_t numel() const { return req("numel").numel; }
  bool is_contiguous() const { return req("is_contiguous").contiguous; }
  bool shares_storage(const Tensor& o) const { return defined() && o.defined() && impl_->storage == o.impl_->storage; }
  // PyTorch's _version: how often the storage was written in place (shared by every view of it). Whoever writes
  // through data() into a tensor that a graph may have saved (a parameter, a buffer) calls bump_version() once per
  // write, so that a backward() needing the old value throws instead of using the new one.
  int64_t version() const { return int64_t(req("version").storage->version()); }
  void bump_version() const { req("bump_version").storage->bump_version(); }

  // Pointer to the first element of contiguous data; throws on a non-contiguous view (call contiguous() first).
  T* data() {
    auto& im = req("data");
    if (!im.contiguous) fail("data", "tensor of shape ", im.shape, " with strides ", im.strides, " is a non-contiguous view; call contiguous() first");
    return im.storage->data() + im.offset;
  }
  const T* data() const { return const_cast<Tensor*>(this)->data(); }
  // Pointer to element 0 of any view, for kernels that walk strides themselves.
  T* strided_data() const {
    auto& im = req("strided_data");
    return im.storage->data() + im.offset;
  }

  T item() const {
    auto& im = req("item");
    if (im.numel != 1) fail("item", "tensor of shape ", im.shape, " has ", im.numel, " elements, item() needs exactly one");
    return im.storage->data()[im.offset];
  }
  // Values in row-major order (copies; handy in tests and I/O).
  std::vector<T> to_vector() const {
    Tensor c = detached_contiguous();
    return std::vector<T>(c.data(), c.data() + c.numel());
  }

  // ---- autograd (defined in autograd.hpp) -------------------------------------------------------------------
  Tensor contiguous() const;  // differentiable; returns *this when already contiguous
  Tensor clone() const;       // differentiable copy with its own storage
  Tensor detach() const;      // shares storage, no graph
  Tensor& requires_grad_(bool requires = true);
  bool requires_grad() const;
  bool is_leaf() const;
  Tensor grad() const;
  void set_grad(const Tensor& g);  // replaces the accumulated gradient (undefined clears it)
  void zero_grad();                // fills an existing gradient with zeros
  Tensor& retain_grad();
  void backward() const;
  void backward(const Tensor& grad_output) const;
  // Name of the op that produced this tensor ("" for leaves and tensors outside the graph).
  std::string grad_fn_name() const;

  // ---- internals used by ops and the engine -----------------------------------------------------------------
  const std::shared_ptr<TensorImpl<T>>& impl() const { return impl_; }
  // Contiguous copy (or *this) without recording a node: kernels use it on their inputs.
  Tensor detached_contiguous() const;

 private:
  TensorImpl<T>& req(const char* op) const {
    if (!impl_) fail(op, "called on an undefined tensor");
    return *impl_;
  }
  std::shared_ptr<TensorImpl<T>> impl_;
};

namespace detail {

// Calls f(offset_in_storage_relative_to_data_origin, linear_index) for every element of a view, in row-major order,
// splitting rows over blocks (rows are the index over all dims but the last).
template <class T, class F>
void for_each_offset(const Tensor<T>& t, F f) {
  const Shape& sh = t.shape();
  const Shape& st = t.strides();
  const int64_t nd = int64_t(sh.size());
  if (t.numel() == 0) return;
  if (nd == 0) {
    f(int64_t(0), int64_t(0));
    return;
  }
  const int64_t inner = sh[nd - 1], istride = st[nd - 1];
  const int64_t rows = t.numel() / inner;
  parallel_for(0, rows, grain_for(inner), [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      int64_t off = 0, rem = r;
      for (int64_t d = nd - 2; d >= 0; --d) {
        off += (rem % sh[d]) * st[d];
        rem /= sh[d];
      }
      for (int64_t i = 0; i < inner; ++i) f(off + i * istride, r * inner + i);
    }
  });
}

template <class T>
void copy_to_contiguous(const Tensor<T>& src, T* dst) {
  const T* s = src.strided_data();
  for_each_offset(src, [&](int64_t off, int64_t i) { dst[i] = s[off]; });
}

}  // namespace detail

template <class T>
Tensor<T> Tensor<T>::detached_contiguous() const {
  auto& im = req("contiguous");
  if (im.contiguous) {
    if (!im.meta) return *this;
    return detach();
  }
  Tensor out = empty(im.shape);
  detail::copy_to_contiguous(*this, out.data());
  return out;
}

template <class T>
std::ostream& operator<<(std::ostream& os, const Tensor<T>& t) {
  if (!t.defined()) return os << "Tensor(undefined)";
  os << "Tensor(" << shape_str(t.shape()) << ", [";
  auto v = t.to_vector();
  const size_t show = std::min<size_t>(v.size(), 32);
  for (size_t i = 0; i < show; ++i) os << (i ? ", " : "") << v[i];
  if (v.size() > show) os << ", ...";
  return os << "])";
}

}  // namespace gatedrccb

#include "autograd.hpp"
