cmake_minimum_required(VERSION 3.18)
project(mutualmocap LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(DEFINED SKBUILD)
  set(_build_python_default ON)
else()
  set(_build_python_default OFF)
endif()
option(MUTUALMOCAP_BUILD_PYTHON "Build the Python extension mutualmocap._core" ${_build_python_default})
option(MUTUALMOCAP_BUILD_TESTS "Build the GoogleTest suite" OFF)
option(MUTUALMOCAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(MUTUALMOCAP_SANITIZE)
  # float-cast-overflow is not part of GCC's "undefined" set; conversions of huge floats to int are UB too.
  add_compile_options(-fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()

# The core: C++17, no Python, usable from any host.
file(GLOB CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/mutualmocap/*.cpp)
add_library(mutualmocap_core STATIC ${CORE_SOURCES})
target_include_directories(mutualmocap_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
find_package(Threads REQUIRED)
target_link_libraries(mutualmocap_core PUBLIC Threads::Threads)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(mutualmocap_core PRIVATE -Wall -Wextra -Wpedantic
    -ffp-contract=off $<$<CONFIG:Release>:-O3 -fno-math-errno -fno-trapping-math>)
endif()
# GCC's x86 tunings stopped emitting hardware gathers in 2023 (the Downfall microcode made them
# slow on the CPUs it affects) and emulate them with scalar loads instead. The rotation kernel
# gathers four values per pixel; on this project's machines (not affected) hardware gathers
# make it 1.4x faster (docs/performance.md), so ask for them where GCC takes the option.
include(CheckCXXCompilerFlag)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  check_cxx_compiler_flag("-mtune-ctrl=use_gather_2parts,use_gather_4parts,use_gather"
    MUTUALMOCAP_HAS_GATHER_TUNING)
  if(MUTUALMOCAP_HAS_GATHER_TUNING)
    target_compile_options(mutualmocap_core PRIVATE
      -mtune-ctrl=use_gather_2parts,use_gather_4parts,use_gather)
  endif()
endif()

if(MUTUALMOCAP_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
    OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  find_package(nanobind CONFIG REQUIRED)
  file(GLOB BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/*.cpp)
  nanobind_add_module(_core NB_STATIC ${BINDING_SOURCES})
  target_link_libraries(_core PRIVATE mutualmocap_core)
  install(TARGETS _core LIBRARY DESTINATION mutualmocap)
endif()

if(MUTUALMOCAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/tests/*.cpp)
  add_executable(mutualmocap_tests ${TEST_SOURCES})
  target_link_libraries(mutualmocap_tests PRIVATE mutualmocap_core GTest::gtest GTest::gtest_main)
  include(GoogleTest)
  gtest_discover_tests(mutualmocap_tests DISCOVERY_TIMEOUT 60)
endif()
