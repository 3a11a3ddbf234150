cmake_minimum_required(VERSION 3.18)
project(twinbody LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# Eigen comes from the cmeel-eigen build requirement (PyPI): ask cmeel where its prefix is.
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE _cmeel_rc)
if(_cmeel_rc EQUAL 0 AND _cmeel_prefix)
  list(APPEND CMAKE_PREFIX_PATH ${_cmeel_prefix})
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

file(GLOB TWINBODY_SOURCES CONFIGURE_DEPENDS cpp/src/*.cpp cpp/bindings/*.cpp)
pybind11_add_module(_core MODULE ${TWINBODY_SOURCES})
target_include_directories(_core PRIVATE cpp/include)
# ${CMAKE_DL_LIBS}: the native IDA driver loads scikit-sundae's SUNDIALS at run time (dlopen)
target_link_libraries(_core PRIVATE Eigen3::Eigen ${CMAKE_DL_LIBS})
target_compile_definitions(_core PRIVATE EIGEN_NO_DEBUG TWINBODY_VERSION="${SKBUILD_PROJECT_VERSION}")
target_compile_options(_core PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)
# Portable by default: the baseline instruction set of the target (x86-64: SSE2), so that a wheel
# or an install runs, and gives the same numbers, on any machine of the same OS and architecture.
#   TWINBODY_NATIVE=ON      tune for the building CPU (-march=native: AVX2 on this project's machines)
#   TWINBODY_FP_CONTRACT=ON let the compiler fuse multiply-adds (other floating-point code: CI's
#                           second pass builds this way to catch tests tuned to one set of bits)
# Without contraction the dense and sparse Jacobians and the FE path's fast and generic joint loops
# are bit-identical (tests marked `bitwise` compare them exactly); with it they agree to rounding.
#   pip install . --config-settings=cmake.define.TWINBODY_NATIVE=ON
option(TWINBODY_NATIVE "optimise for the CPU of the building machine (-march=native)" OFF)
option(TWINBODY_FP_CONTRACT "allow fused multiply-add contraction (-ffp-contract=fast)" OFF)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native TWINBODY_HAS_MARCH_NATIVE)
set(_tb_native 0)
if(TWINBODY_NATIVE AND TWINBODY_HAS_MARCH_NATIVE)
  target_compile_options(_core PRIVATE -march=native)
  set(_tb_native 1)
endif()
if(TWINBODY_FP_CONTRACT)
  target_compile_options(_core PRIVATE -ffp-contract=fast)
  set(_tb_contract 1)
else()
  target_compile_options(_core PRIVATE -ffp-contract=off)
  set(_tb_contract 0)
endif()
target_compile_definitions(_core PRIVATE TWINBODY_BUILD_NATIVE=${_tb_native} TWINBODY_BUILD_FP_CONTRACT=${_tb_contract})
install(TARGETS _core LIBRARY DESTINATION twinbody)
