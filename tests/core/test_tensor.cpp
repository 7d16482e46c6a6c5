// Tensor basics: factories, views, contiguity, item, errors.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;

TEST_CASE("from_vector keeps values and checks the count") {
  auto t = Tensor<float>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  CHECK(t.shape() == gatedrccb::Shape{2, 3});
  CHECK(t.numel() == 6);
  CHECK(t.is_contiguous());
  CHECK(t.data()[4] == 5.0f);
  CHECK_GR_ERROR(Tensor<float>::from_vector({2, 3}, {1, 2, 3}), "from_vector:", "[2,3]", "got 3");
}

TEST_CASE("0-dim tensors hold one element") {
  auto s = Tensor<double>::scalar(2.5);
  CHECK(s.dim() == 0);
  CHECK(s.numel() == 1);
  CHECK(s.item() == 2.5);
  CHECK_GR_ERROR(Tensor<double>::zeros({2}).item(), "item:", "[2]");
}

TEST_CASE("storage is 64-byte aligned") {
  for (int64_t n : {1, 3, 17, 1000}) {
    auto t = Tensor<float>::zeros({n});
    CHECK(reinterpret_cast<uintptr_t>(t.data()) % 64 == 0);
  }
}

TEST_CASE("data() on a non-contiguous view throws; contiguous() copies only when needed") {
  auto t = Tensor<float>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  auto v = Tensor<float>::make_view(t, {3, 2}, {1, 3}, 0);  // the transpose
  CHECK_FALSE(v.is_contiguous());
  CHECK_GR_ERROR(v.data(), "data:", "[3,2]", "non-contiguous");
  auto c = v.contiguous();
  CHECK(c.is_contiguous());
  CHECK(c.to_vector() == std::vector<float>{1, 4, 2, 5, 3, 6});
  CHECK_FALSE(c.shares_storage(t));
  CHECK(t.contiguous().shares_storage(t));
}
