# Finds the project's third-party dependencies (all from Debian 12 packages,
# installed by scripts/setup).

find_package(absl CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Eigen3 CONFIG REQUIRED)
find_package(Threads REQUIRED)
# libcrypto (Debian's libssl-dev): the store's SHA-256 (store/sha256.cc).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
# libzip (libzip-dev): predictor/archive_check.cc reads LibTorch's archives.
# Through pkg-config: Debian 12's libzip CMake config names the zipcmp tool
# of a package libzip-dev does not install, and fails.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
# LibTorch 1.13 (Debian's libtorch-dev, CPU, OpenMP). Only the model code in
# predictor/ includes it; see README "Build cost".
find_package(Torch REQUIRED)
if(DCM_BUILD_TESTS)
  find_package(GTest CONFIG REQUIRED)
endif()

# Debian's split OpenCV packages (libopencv-core-dev, ...) ship no CMake
# config, so the headers and the three or four libraries we use are found here.
find_path(DCM_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
set(DCM_OPENCV_LIBS)
foreach(_mod core imgproc imgcodecs)
  find_library(DCM_OPENCV_${_mod}_LIB opencv_${_mod} REQUIRED)
  list(APPEND DCM_OPENCV_LIBS ${DCM_OPENCV_${_mod}_LIB})
endforeach()
add_library(dcm_opencv INTERFACE)
target_include_directories(dcm_opencv SYSTEM INTERFACE ${DCM_OPENCV_INCLUDE_DIR})
target_link_libraries(dcm_opencv INTERFACE ${DCM_OPENCV_LIBS})
add_library(dcm::opencv ALIAS dcm_opencv)

# videoio is optional: the median background builder reads videos with it.
find_library(DCM_OPENCV_videoio_LIB opencv_videoio)
if(DCM_OPENCV_videoio_LIB AND EXISTS "${DCM_OPENCV_INCLUDE_DIR}/opencv2/videoio.hpp")
  set(DCM_HAVE_VIDEOIO ON)
  add_library(dcm_opencv_videoio INTERFACE)
  target_link_libraries(dcm_opencv_videoio INTERFACE dcm::opencv ${DCM_OPENCV_videoio_LIB})
  target_compile_definitions(dcm_opencv_videoio INTERFACE DCM_HAVE_VIDEOIO=1)
  add_library(dcm::opencv_videoio ALIAS dcm_opencv_videoio)
else()
  set(DCM_HAVE_VIDEOIO OFF)
  message(STATUS "opencv_videoio not found: background builder reads frame folders only")
endif()

# gRPC 1.51 + Protobuf 3.21 (the service contract in proto/), prometheus-cpp
# (metrics exposition in server/).
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
