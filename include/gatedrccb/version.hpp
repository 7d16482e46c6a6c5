#pragma once
// Version of the gatedrccb library (kept in sync with project(VERSION) in CMakeLists.txt).
#define GATEDRCCB_VERSION_MAJOR 0
#define GATEDRCCB_VERSION_MINOR 1
#define GATEDRCCB_VERSION_PATCH 0
#define GATEDRCCB_VERSION_STRING "0.1.0"

namespace gatedrccb {
inline constexpr int version_major = GATEDRCCB_VERSION_MAJOR;
inline constexpr int version_minor = GATEDRCCB_VERSION_MINOR;
inline constexpr int version_patch = GATEDRCCB_VERSION_PATCH;
inline constexpr const char* version_string = GATEDRCCB_VERSION_STRING;
}  // namespace gatedrccb
