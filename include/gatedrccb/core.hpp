#pragma once
// The engine core: Tensor, storage, shapes, autograd, Generator, threads, errors.
#include "core/autograd.hpp"
#include "core/error.hpp"
#include "core/generator.hpp"
#include "core/parallel.hpp"
#include "core/shape.hpp"
#include "core/storage.hpp"
#include "core/tensor.hpp"
#include "version.hpp"
