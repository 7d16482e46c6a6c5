#pragma once
// gatedrccb::Error and the helpers every op uses to validate its arguments before any kernel runs.
// Messages start with the op name and a colon and give the shapes, e.g.
//   conv2d: input [1,3,32,32] has 3 channels but weight [8,4,3,3] expects 4 (groups=1)
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace gatedrccb {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

using Shape = std::vector<int64_t>;

// "[2,3,4]"; "[]" for a 0-dim tensor.
inline std::string shape_str(const Shape& s) {
  std::string r = "[";
  for (size_t i = 0; i < s.size(); ++i) {
    if (i) r += ",";
    r += std::to_string(s[i]);
  }
  return r + "]";
}

namespace detail {
inline void append_all(std::ostringstream&) {}
template <class A, class... R>
void append_all(std::ostringstream& os, const A& a, const R&... r) {
  if constexpr (std::is_same_v<std::decay_t<A>, Shape>)
    os << shape_str(a);
  else
    os << a;
  append_all(os, r...);
}
}  // namespace detail

// Builds "op: <parts...>" (Shapes are printed as [a,b,c]) and throws it as gatedrccb::Error.
template <class... Parts>
[[noreturn]] void fail(const char* op, const Parts&... parts) {
  std::ostringstream os;
  os << op << ": ";
  detail::append_all(os, parts...);
  throw Error(os.str());
}

template <class... Parts>
void check(bool cond, const char* op, const Parts&... parts) {
  if (!cond) fail(op, parts...);
}

}  // namespace gatedrccb
