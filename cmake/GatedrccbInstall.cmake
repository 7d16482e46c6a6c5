# Install rules and the exported package config: find_package(gatedrccb CONFIG [COMPONENTS io]).
include(CMakePackageConfigHelpers)

install(DIRECTORY "${PROJECT_SOURCE_DIR}/include/gatedrccb" DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(gatedrccb_targets gatedrccb)
if(TARGET gatedrccb_io)
  list(APPEND gatedrccb_targets gatedrccb_io)
endif()
install(TARGETS ${gatedrccb_targets} EXPORT gatedrccbTargets)
set(GATEDRCCB_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/gatedrccb")
install(EXPORT gatedrccbTargets NAMESPACE gatedrccb:: DESTINATION "${GATEDRCCB_CMAKE_DIR}")

configure_package_config_file("${PROJECT_SOURCE_DIR}/cmake/gatedrccbConfig.cmake.in"
  "${PROJECT_BINARY_DIR}/gatedrccbConfig.cmake" INSTALL_DESTINATION "${GATEDRCCB_CMAKE_DIR}")
# Header-only: the version file does not depend on the architecture.
write_basic_package_version_file("${PROJECT_BINARY_DIR}/gatedrccbConfigVersion.cmake"
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES "${PROJECT_BINARY_DIR}/gatedrccbConfig.cmake" "${PROJECT_BINARY_DIR}/gatedrccbConfigVersion.cmake"
  DESTINATION "${GATEDRCCB_CMAKE_DIR}")
install(FILES "${PROJECT_SOURCE_DIR}/LICENSE" DESTINATION "${CMAKE_INSTALL_DATADIR}/doc/gatedrccb")
