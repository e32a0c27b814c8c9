/// @file math.h
/// @brief Small math shared by the kernels on CPU and GPU (CUMULO_HOSTDEV).
#pragma once
#include "cumulo/hostdev.h"

namespace cumulo {

/// a + t·(b − a): the value at t between a (t = 0) and b (t = 1), in
/// std::lerp's argument order (C++20), everywhere in the tree.
CUMULO_HOSTDEV inline float lerp(float a, float b, float t) { return a + t * (b - a); }

} // namespace cumulo
