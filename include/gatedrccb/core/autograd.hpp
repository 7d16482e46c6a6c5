#pragma once
// Reverse-mode autodiff, define-by-run (docs/ARCHITECTURE.md). An op whose inputs require grad records one Node: its
// name, the autograd Meta of each input (not the input's data), the input shapes, and a backward closure that
// captures only what backward needs. backward() orders the reachable nodes topologically (iteratively, no
// recursion), runs each once, accumulates gradients, checks each gradient's shape, and frees each node's closure
// and edges as soon as it ran, so saved tensors die early and a second backward through a freed graph throws.
// An op with several outputs records one node for all of them (record_multi). A node may also record the storage
// versions of the tensors its backward reads (save_versions); backward throws, naming the op, when one of them was
// written in place after the forward pass.
#include <array>
#include <atomic>
#include <string>
#include <vector>

#include "profiler.hpp"
#include "tensor.hpp"

namespace gatedrccb {

namespace autograd {

// Gradients of the inputs, in input order; an undefined tensor where an input gets none.
// `needs[i]` tells whether input i wants a gradient, so a backward can skip work nobody uses.
template <class T>
using BackwardFn = std::function<std::vector<Tensor<T>>(const Tensor<T>& grad_output, const std::vector<bool>& needs)>;
// The backward of a node with several outputs (record_multi): one gradient per output, undefined where none arrived.
template <class T>
using MultiBackwardFn =
    std::function<std::vector<Tensor<T>>(const std::vector<Tensor<T>>& grad_outputs, const std::vector<bool>& needs)>;

// A tensor a node's backward reads, with its storage's version when it was saved (save_versions). Holding the impl
// keeps nothing alive longer than the closure, which holds the same tensor.
template <class T>
struct SavedVersion {
  std::shared_ptr<TensorImpl<T>> impl;
  uint64_t version = 0;
};

template <class T>
struct Node {
  std::string name;
  std::vector<std::shared_ptr<Meta<T>>> inputs;  // null where that input needs no gradient
  std::vector<Shape> input_shapes;
  BackwardFn<T> fn;             // single-output nodes (record)
  MultiBackwardFn<T> multi_fn;  // multi-output nodes (record_multi)
  std::weak_ptr<Meta<T>> output;                // a single-output node's output, for retain_grad()
  std::vector<std::weak_ptr<Meta<T>>> outputs;  // a multi-output node's outputs by slot (empty otherwise)
  // Saved tensors whose versions backward checks: inline room for the usual two or three, the rest in `more_saved`
  // (the recording cost per node is a few allocations; this keeps it from growing by one).
  std::array<SavedVersion<T>, 3> saved;
  size_t num_saved = 0;
  std::vector<SavedVersion<T>> more_saved;
  bool released = false;
  // State of the backward pass that visits this node (reset at each visit, see run_backward).
  uint64_t visit = 0;
  int deps = 0;
  Tensor<T> pending;                 // the gradient of a single-output node's output
  std::vector<Tensor<T>> pendings;   // a multi-output node's, by slot

  bool multi() const { return !outputs.empty(); }
  Tensor<T>& pending_slot(int slot) { return multi() ? pendings[size_t(slot)] : pending; }

  Node() = default;
  Node(const Node&) = delete;
  Node& operator=(const Node&) = delete;
  // A graph dropped without backward() would otherwise be destroyed recursively, one stack frame per node, and
  // overflow the stack on long chains: unlink the nodes this one solely owns iteratively instead.
  ~Node();
};

template <class T>
struct Meta {
  bool requires_grad = false;  // leaves only
  bool retain = false;
  std::shared_ptr<Node<T>> grad_fn;  // null for leaves
  int output_nr = 0;                 // which output of grad_fn this is (0 but for multi-output nodes)
  Tensor<T> grad;
  bool wants_grad() const { return requires_grad || grad_fn != nullptr; }
};

template <class T>
Node<T>::~Node() {
  std::vector<std::shared_ptr<Meta<T>>> stack = std::move(inputs);
  while (!stack.empty()) {
    std::shared_ptr<Meta<T>> m = std::move(stack.back());
    stack.pop_back();
    if (m && m.use_count() == 1 && m->grad_fn && m->grad_fn.use_count() == 1) {
      for (auto& in : m->grad_fn->inputs) stack.push_back(std::move(in));
      m->grad_fn->inputs.clear();
    }
  }
}

inline bool& grad_mode_flag() {
  thread_local bool enabled = true;
  return enabled;
}
inline bool& anomaly_flag() {
  static bool enabled = false;
  return enabled;
}

}  // namespace autograd

// RAII: no graph is recorded on this thread while it lives.
class NoGradGuard {
 public:
  NoGradGuard() : prev_(autograd::grad_mode_flag()) { autograd::grad_mode_flag() = false; }
  ~NoGradGuard() { autograd::grad_mode_flag() = prev_; }
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool prev_;
};

inline bool is_grad_enabled() { return autograd::grad_mode_flag(); }
// With anomaly detection on, backward checks every gradient an op produced and throws naming the first op whose
// gradient has a NaN or Inf.
inline void detect_anomaly(bool on) { autograd::anomaly_flag() = on; }
inline bool is_anomaly_enabled() { return autograd::anomaly_flag(); }

namespace autograd {

// True when an op with these inputs must record a node.
template <class T>
bool should_record(std::initializer_list<const Tensor<T>*> inputs) {
  if (!grad_mode_flag()) return false;
  for (auto* t : inputs)
    if (t && t->defined() && t->requires_grad()) return true;
  return false;
}
template <class T>
bool should_record(const std::vector<Tensor<T>>& inputs) {
  if (!grad_mode_flag()) return false;
  for (auto& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

template <class T>
std::shared_ptr<Node<T>> make_node(const char* name, const std::vector<Tensor<T>>& inputs) {
  auto node = std::make_shared<Node<T>>();
  node->name = name;
  node->inputs.reserve(inputs.size());
  node->input_shapes.reserve(inputs.size());
  for (auto& t : inputs) {
    if (t.defined() && t.requires_grad()) {
      auto& m = t.impl()->meta;
      node->inputs.push_back(m);
      node->input_shapes.push_back(t.shape());
    } else {
      node->inputs.push_back(nullptr);
      node->input_shapes.push_back(t.defined() ? t.shape() : Shape{});
    }
  }
  return node;
}

// Attaches a node to `out` (a fresh result of the op). Inputs that are undefined or need no gradient get no edge.
template <class T>
void record(Tensor<T>& out, const char* name, const std::vector<Tensor<T>>& inputs, BackwardFn<T> fn) {
  auto node = make_node(name, inputs);
  node->fn = std::move(fn);
  auto meta = std::make_shared<Meta<T>>();
  meta->grad_fn = node;
  node->output = meta;
  out.impl()->meta = meta;
}

// Ops and modules with several outputs record ONE node for all of them (PyTorch's model: a Node with several output
// slots). Each output's autograd state points at that node with its slot number; backward runs the node once, after
// every reachable consumer of every output has delivered its gradient, and passes `fn` one gradient per output in
// output order. An output that no gradient reached (the loss used only some of the outputs) gets an UNDEFINED
// tensor, not zeros: the backward treats it as zero and skips its term, so nobody fills or adds a zero tensor;
// a node none of whose outputs got a gradient does not run at all. (One node per output instead would run the
// shared part of the backward once per output and could not share work between the outputs' terms.)
// `fn` returns one gradient per input, undefined where an input gets none, as a single-output backward does.
// Records nothing and returns false when grad mode is off or no input requires grad, so an op can call it
// unconditionally. The outputs must be fresh results of the op: defined, distinct, not yet part of a graph.
template <class T>
bool record_multi(const std::vector<Tensor<T>>& outputs, const char* name, const std::vector<Tensor<T>>& inputs,
                  MultiBackwardFn<T> fn) {
  if (!should_record(inputs)) return false;
  if (outputs.empty()) fail(name, "record_multi: no outputs");
  for (size_t i = 0; i < outputs.size(); ++i) {
    const Tensor<T>& o = outputs[i];
    if (!o.defined()) fail(name, "record_multi: output ", i, " is undefined");
    if (o.impl()->meta && o.impl()->meta->wants_grad())
      fail(name, "record_multi: output ", i, " of shape ", o.shape(), " already requires grad (",
           o.impl()->meta->grad_fn ? "it is the output of '" + o.impl()->meta->grad_fn->name + "'" : "a leaf",
           "); the outputs must be fresh results");
    for (size_t j = 0; j < i; ++j)
      if (outputs[j].impl() == o.impl()) fail(name, "record_multi: outputs ", j, " and ", i, " are the same tensor");
  }
  auto node = make_node(name, inputs);
  node->multi_fn = std::move(fn);
  node->outputs.reserve(outputs.size());
  for (size_t i = 0; i < outputs.size(); ++i) {
    auto meta = std::make_shared<Meta<T>>();
    meta->grad_fn = node;
    meta->output_nr = int(i);
    node->outputs.push_back(meta);
    outputs[i].impl()->meta = meta;
  }
  return true;
}

// Records, on the node that produced `out`, the storage version of each tensor its backward reads (undefined ones
// are skipped; nothing happens when `out` was not recorded). When that node runs, backward throws, naming the op,
// if one of them was written in place since (an optimizer step, nn::init, load_state_dict, running statistics):
// the gradient would otherwise silently use the new values. Ops call it for the saved tensors that may share
// storage with a tensor the user can overwrite (their inputs), after record / record_multi.
template <class T>
void save_versions(const Tensor<T>& out, std::initializer_list<Tensor<T>> saved) {
  const auto& m = out.impl()->meta;
  if (!m || !m->grad_fn) return;
  Node<T>& n = *m->grad_fn;
  for (const Tensor<T>& t : saved) {
    if (!t.defined()) continue;
    SavedVersion<T> sv{t.impl(), t.impl()->storage->version()};
    if (n.num_saved < n.saved.size())
      n.saved[n.num_saved++] = std::move(sv);
    else
      n.more_saved.push_back(std::move(sv));
  }
}

template <class T>
void check_saved_versions(const Node<T>& n) {
  auto check = [&](const SavedVersion<T>& sv) {
    const uint64_t now = sv.impl->storage->version();
    if (now != sv.version)
      fail("backward", "one of the variables needed for gradient computation has been modified by an inplace "
           "operation: the tensor of shape ", sv.impl->shape, " saved by '", n.name, "' is at version ", now,
           "; expected version ", sv.version, " (it was written in place after the forward pass, e.g. by an "
           "optimizer step, nn::init, load_state_dict or batch norm's running statistics; step after backward)");
  };
  for (size_t i = 0; i < n.num_saved; ++i) check(n.saved[i]);
  for (auto& sv : n.more_saved) check(sv);
}

inline uint64_t next_backward_pass() {
  static std::atomic<uint64_t> pass{0};
  return ++pass;
}

template <class T>
Tensor<T> contiguous_copy(const Tensor<T>& t) {
  Tensor<T> out = Tensor<T>::empty(t.shape());
  detail::copy_to_contiguous(t, out.data());
  return out;
}

// dst += src elementwise (same shapes; dst contiguous, src any layout).
template <class T>
void add_into(Tensor<T>& dst, const Tensor<T>& src) {
  T* d = dst.data();
  if (src.is_contiguous()) {
    const T* s = src.data();
    parallel_for(0, dst.numel(), 65536, [&](int64_t a, int64_t b) {
      for (int64_t i = a; i < b; ++i) d[i] += s[i];
    });
  } else {
    const T* s = src.strided_data();
    detail::for_each_offset(src, [&](int64_t off, int64_t i) { d[i] += s[off]; });
  }
}

template <class T>
void accumulate(Tensor<T>& slot, const Tensor<T>& g) {
  if (!slot.defined()) {
    // Take g's buffer when nothing else can see it (the usual case: a fresh gradient from a backward kernel);
    // otherwise copy, since g may alias another gradient, a saved tensor or the caller's grad_output.
    const auto& im = g.impl();
    const bool sole = im.use_count() == 1 && im->storage.use_count() == 1 && im->contiguous && im->offset == 0 &&
                      im->storage->size() == im->numel && !im->meta;
    slot = sole ? g : contiguous_copy(g);
  } else {
    add_into(slot, g);
  }
}

template <class T>
bool all_finite(const Tensor<T>& t) {
  Tensor<T> c = t.detached_contiguous();
  const T* p = c.data();
  for (int64_t i = 0; i < c.numel(); ++i)
    if (!std::isfinite(p[i])) return false;
  return true;
}

template <class T>
void run_backward(const Tensor<T>& root, const Tensor<T>& grad_output) {
  NoGradGuard no_grad;  // backward closures compute with ops; they must not record
  auto meta = root.impl()->meta;
  if (!meta || !meta->wants_grad())
    fail("backward", "tensor of shape ", root.shape(), " does not require grad and has no grad_fn");
  if (grad_output.shape() != root.shape())
    fail("backward", "grad_output of shape ", grad_output.shape(), " does not match the tensor's shape ", root.shape());
  if (!meta->grad_fn) {
    // grad_output is the caller's tensor, seen here through a reference (its use_count says nothing about who
    // else holds it): a second handle makes accumulate() copy it instead of taking its buffer.
    accumulate(meta->grad, Tensor<T>(grad_output));
    return;
  }
  // Collect the reachable nodes and count, for each, how many edges from reachable nodes feed gradient into it.
  // The per-pass state lives in the nodes; `visit` tells a node seen in this pass from one left over from an
  // earlier pass (or one that threw), whose state is reset on first sight.
  const uint64_t pass = next_backward_pass();
  auto enter = [pass](Node<T>& n) {
    n.visit = pass;
    n.deps = 0;
    n.pending = Tensor<T>();
    if (n.multi()) n.pendings.assign(n.outputs.size(), Tensor<T>());
  };
  std::vector<std::shared_ptr<Node<T>>> nodes;  // keeps every node alive until the pass ends
  std::vector<std::shared_ptr<Node<T>>> stack{meta->grad_fn};
  enter(*meta->grad_fn);
  while (!stack.empty()) {
    auto n = stack.back();
    stack.pop_back();
    if (n->released)
      fail("backward", "the graph through '", n->name,
           "' was already freed by an earlier backward(); recompute the forward pass to differentiate again");
    for (auto& in : n->inputs) {
      if (!in || !in->grad_fn) continue;
      Node<T>& c = *in->grad_fn;
      if (c.visit != pass) {
        enter(c);
        stack.push_back(in->grad_fn);
      }
      ++c.deps;
    }
    nodes.push_back(std::move(n));
  }
  meta->grad_fn->pending_slot(meta->output_nr) = grad_output;
  std::vector<std::shared_ptr<Node<T>>> ready{meta->grad_fn};
  std::vector<Tensor<T>> grads;
  while (!ready.empty()) {
    auto n = ready.back();
    ready.pop_back();
    grads.clear();
    std::vector<bool> needs;
    bool ran = false;
    auto need_list = [&] {
      ran = true;
      needs.resize(n->inputs.size());
      for (size_t i = 0; i < needs.size(); ++i) needs[i] = n->inputs[i] != nullptr;
    };
    if (!n->multi()) {
      Tensor<T> g = std::move(n->pending);
      n->pending = Tensor<T>();
      if (auto out = n->output.lock(); out && out->retain && g.defined()) accumulate(out->grad, g);
      if (g.defined() && n->fn) {
        check_saved_versions(*n);
        need_list();
        profiler::Scope prof(n->name, "Backward");
        grads = n->fn(g, needs);
      }
    } else {
      std::vector<Tensor<T>> gs = std::move(n->pendings);
      n->pendings.clear();
      bool any = false;
      for (size_t k = 0; k < gs.size(); ++k) {
        if (!gs[k].defined()) continue;
        any = true;
        if (auto out = n->outputs[k].lock(); out && out->retain) accumulate(out->grad, gs[k]);
      }
      if (any && n->multi_fn) {
        check_saved_versions(*n);
        need_list();
        profiler::Scope prof(n->name, "Backward");
        grads = n->multi_fn(gs, needs);
      }
    }
    if (ran) {
      if (grads.size() != n->inputs.size())
        fail("backward", "op '", n->name, "' returned ", grads.size(), " gradients for ", n->inputs.size(), " inputs");
      for (size_t i = 0; i < grads.size(); ++i) {
        if (!n->inputs[i] || !grads[i].defined()) continue;
        if (grads[i].shape() != n->input_shapes[i])
          fail("backward", "op '", n->name, "' returned a gradient of shape ", grads[i].shape(), " for input ", i,
               " of shape ", n->input_shapes[i]);
        if (anomaly_flag() && !all_finite(grads[i]))
          fail("backward", "anomaly: op '", n->name, "' produced a non-finite gradient for input ", i, " of shape ",
               n->input_shapes[i]);
        auto& in = n->inputs[i];
        if (in->grad_fn) {
          Tensor<T>& slot = in->grad_fn->pending_slot(in->output_nr);
          if (!slot.defined()) {
            slot = std::move(grads[i]);
          } else {
            Tensor<T> s = contiguous_copy(slot);
            add_into(s, grads[i]);
            slot = s;
          }
        } else if (in->requires_grad) {
          accumulate(in->grad, grads[i]);
        }
        grads[i] = Tensor<T>();
      }
    }
    for (auto& in : n->inputs) {
      if (!in || !in->grad_fn) continue;
      if (--in->grad_fn->deps == 0) ready.push_back(in->grad_fn);
    }
    // Free what this node held: its saved tensors (in the closure) and its edges.
    n->fn = nullptr;
    n->multi_fn = nullptr;
    n->inputs.clear();
    for (auto& sv : n->saved) sv = SavedVersion<T>();
    n->more_saved.clear();
    n->released = true;
  }
}

}  // namespace autograd

// ---- Tensor members that touch autograd ---------------------------------------------------------------------

template <class T>
bool Tensor<T>::requires_grad() const {
  auto& m = req("requires_grad").meta;
  return m && m->wants_grad();
}

template <class T>
bool Tensor<T>::is_leaf() const {
  auto& m = req("is_leaf").meta;
  return !m || !m->grad_fn;
}

template <class T>
Tensor<T>& Tensor<T>::requires_grad_(bool requires) {
  auto& im = req("requires_grad_");
  if (im.meta && im.meta->grad_fn) {
    if (!requires)
      fail("requires_grad_", "tensor of shape ", im.shape, " is the output of '", im.meta->grad_fn->name,
           "'; only leaf tensors can stop requiring grad (use detach())");
    return *this;
  }
  if (!im.meta) im.meta = std::make_shared<autograd::Meta<T>>();
  im.meta->requires_grad = requires;
  return *this;
}

template <class T>
Tensor<T> Tensor<T>::grad() const {
  auto& m = req("grad").meta;
  return m ? m->grad : Tensor<T>();
}

template <class T>
void Tensor<T>::set_grad(const Tensor<T>& g) {
  auto& im = req("set_grad");
  if (g.defined() && g.shape() != im.shape)
    fail("set_grad", "gradient of shape ", g.shape(), " does not match the tensor's shape ", im.shape);
  if (!im.meta) im.meta = std::make_shared<autograd::Meta<T>>();
  im.meta->grad = g.defined() ? autograd::contiguous_copy(g) : Tensor<T>();
}

template <class T>
void Tensor<T>::zero_grad() {
  auto& m = req("zero_grad").meta;
  if (m && m->grad.defined()) {
    std::fill_n(m->grad.data(), m->grad.numel(), T(0));
    m->grad.bump_version();
  }
}

template <class T>
Tensor<T>& Tensor<T>::retain_grad() {
  auto& im = req("retain_grad");
  if (!im.meta || !im.meta->wants_grad())
    fail("retain_grad", "tensor of shape ", im.shape, " does not require grad");
  im.meta->retain = true;
  return *this;
}

template <class T>
std::string Tensor<T>::grad_fn_name() const {
  auto& m = req("grad_fn_name").meta;
  return m && m->grad_fn ? m->grad_fn->name : std::string();
}

template <class T>
void Tensor<T>::backward() const {
  auto& im = req("backward");
  if (im.numel != 1)
    fail("backward", "tensor of shape ", im.shape, " has ", im.numel,
         " elements; backward() without grad_output needs exactly one (pass grad_output)");
  autograd::run_backward(*this, Tensor<T>::full(im.shape, T(1)));
}

template <class T>
void Tensor<T>::backward(const Tensor<T>& grad_output) const {
  req("backward");
  if (!grad_output.defined()) fail("backward", "grad_output is undefined");
  autograd::run_backward(*this, grad_output);
}

template <class T>
Tensor<T> Tensor<T>::detach() const {
  auto& im = req("detach");
  return make_view(*this, im.shape, im.strides, im.offset);
}

template <class T>
Tensor<T> Tensor<T>::contiguous() const {
  if (req("contiguous").contiguous) return *this;
  Tensor<T> out = autograd::contiguous_copy(*this);
  if (autograd::should_record<T>({this}))
    autograd::record<T>(out, "contiguous", {*this}, [](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{g};
    });
  return out;
}

template <class T>
Tensor<T> Tensor<T>::clone() const {
  req("clone");
  Tensor<T> out = autograd::contiguous_copy(*this);
  if (autograd::should_record<T>({this}))
    autograd::record<T>(out, "clone", {*this}, [](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{g};
    });
  return out;
}

}  // namespace gatedrccb
