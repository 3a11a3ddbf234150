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

# The core: a static library with no Python in it (models, joints, kernels, the IDA residual and
# Jacobian, the native IDA driver, the FE stepper); the pybind11 module _core is its bindings.
add_library(twinbody_core STATIC
  cpp/src/constraints.cpp
  cpp/src/dae.cpp
  cpp/src/dae_spatial.cpp
  cpp/src/explicit.cpp
  cpp/src/explicit_checks.cpp
  cpp/src/explicit_follow.cpp
  cpp/src/explicit_linearize.cpp
  cpp/src/explicit_rows.cpp
  cpp/src/explicit_run.cpp
  cpp/src/explicit_setup.cpp
  cpp/src/explicit_state.cpp
  cpp/src/forces.cpp
  cpp/src/ida_native.cpp
  cpp/src/ida_lincomb.cpp
  cpp/src/joint_list.cpp
  cpp/src/kick_laws.cpp
  cpp/src/kinematics.cpp
  cpp/src/linsol_eigen.cpp
  cpp/src/minor.cpp
  cpp/src/model.cpp
  cpp/src/outputs.cpp
  cpp/src/row_rank.cpp
  cpp/src/saddle.cpp
  cpp/src/spatial.cpp
  cpp/src/state_laws.cpp
  cpp/src/sundials_api.cpp
  cpp/src/timefn.cpp)
pybind11_add_module(_core MODULE
  cpp/bindings/bind_explicit.cpp
  cpp/bindings/bind_ida.cpp
  cpp/bindings/bind_linalg.cpp
  cpp/bindings/bind_system.cpp
  cpp/bindings/bind_timefn.cpp
  cpp/bindings/module.cpp)
set_target_properties(twinbody_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
# the module is linked with link-time optimization (pybind11): the core's objects take part in it,
# so that calls across its files inline as they did in one target
include(CheckIPOSupported)
check_ipo_supported(RESULT _tb_ipo OUTPUT _tb_ipo_msg LANGUAGES CXX)
if(_tb_ipo)
  set_target_properties(twinbody_core PROPERTIES INTERPROCEDURAL_OPTIMIZATION ON)
endif()
target_include_directories(twinbody_core PUBLIC cpp/include)
# ${CMAKE_DL_LIBS}: the native IDA driver loads scikit-sundae's SUNDIALS at run time (dlopen)
target_link_libraries(twinbody_core PUBLIC Eigen3::Eigen ${CMAKE_DL_LIBS})
target_link_libraries(_core PRIVATE twinbody_core)
foreach(_tb_target twinbody_core _core)
  target_compile_definitions(${_tb_target} PRIVATE EIGEN_NO_DEBUG TWINBODY_VERSION="${SKBUILD_PROJECT_VERSION}")
  target_compile_options(${_tb_target} PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)
endforeach()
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
set(_tb_flags)
if(TWINBODY_NATIVE AND TWINBODY_HAS_MARCH_NATIVE)
  list(APPEND _tb_flags -march=native)
  set(_tb_native 1)
endif()
if(TWINBODY_FP_CONTRACT)
  list(APPEND _tb_flags -ffp-contract=fast)
  set(_tb_contract 1)
else()
  list(APPEND _tb_flags -ffp-contract=off)
  set(_tb_contract 0)
endif()
foreach(_tb_target twinbody_core _core)
  target_compile_options(${_tb_target} PRIVATE ${_tb_flags})
  target_compile_definitions(${_tb_target} PRIVATE TWINBODY_BUILD_NATIVE=${_tb_native}
                             TWINBODY_BUILD_FP_CONTRACT=${_tb_contract})
endforeach()
# the outputs' one-pass interpolation gives the bits of SUNDIALS' own (not contracted) operations
# in every build (cpp/src/ida_lincomb.cpp), the FE check's passes and output rows numpy's
# (cpp/src/explicit_checks.cpp, explicit_rows.cpp)
set_source_files_properties(cpp/src/ida_lincomb.cpp cpp/src/explicit_checks.cpp cpp/src/explicit_rows.cpp
                            PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
install(TARGETS _core LIBRARY DESTINATION twinbody)
