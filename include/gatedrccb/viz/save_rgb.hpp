#pragma once
// Writing a picture: a 3×H×W RGB image in [0, 1] as an 8-bit PNG (through io/image.hpp, written to a temporary
// name and renamed like every file the project writes).
#include <algorithm>
#include <string>
#include <vector>

#include "../core/tensor.hpp"
#include "../io/image.hpp"

namespace gatedrccb::viz {

// Saves a 3×H×W image in [0, 1] as an 8-bit PNG.
inline void save_rgb(const std::string& path, const Tensor<float>& img) {
  std::vector<float> v = img.to_vector();
  for (float& x : v) x = std::min(255.f, std::max(0.f, x * 255.f));
  io::save_png8(path, Tensor<float>::from_vector(img.shape(), v));
}

}  // namespace gatedrccb::viz
