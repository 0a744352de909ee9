cmake_minimum_required(VERSION 3.16)
project(dermis VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(DERMIS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DERMIS_BUILD_TESTS "Build the Catch2 tests" ON)
option(DERMIS_BUILD_BENCH "Build the benchmark harness" ON)

find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(draco REQUIRED)
find_package(zstd REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)  # Debian's libstb-dev: stb_image(_write), stb_easy_font

add_library(dermis_warnings INTERFACE)
target_compile_options(dermis_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
if(DERMIS_SANITIZE)
  target_compile_options(dermis_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(dermis_warnings INTERFACE -fsanitize=address,undefined)
endif()

# kernels: pure geometry on caller-owned arrays. No I/O, no logging, no global state.
add_library(dermis_kernels
  kernels/normals.cpp
  kernels/mapping.cpp
  kernels/loop_subdivision.cpp
  kernels/metrics.cpp
  kernels/mesh_stats.cpp
  kernels/border.cpp
  kernels/rbf.cpp)
target_include_directories(dermis_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_kernels PRIVATE dermis_warnings Eigen3::Eigen)

# formats: readers and writers on byte views, plus thin file wrappers.
add_library(dermis_formats
  formats/error.cpp
  formats/byte_source.cpp
  formats/atomic_file.cpp
  formats/ply.cpp
  formats/obj.cpp
  formats/stl.cpp
  formats/drc.cpp
  formats/mesh_io.cpp
  formats/skin.cpp
  formats/checksum.cpp
  formats/landmarks.cpp
  formats/detail.cpp)
target_include_directories(dermis_formats PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_formats PUBLIC dermis_kernels PRIVATE dermis_warnings draco::draco zstd::libzstd_shared)

# engine: acceleration structures, task graphs, pipelines.
add_library(dermis_engine
  engine/candidate_grid.cpp
  engine/control.cpp
  engine/sweep.cpp
  engine/parameterize.cpp
  engine/reconstruct.cpp
  engine/compare.cpp
  engine/embree_scene.cpp
  engine/simplify.cpp
  engine/interrupt.cpp
  engine/huge_pages.cpp
  engine/heap_warmer.cpp
  engine/generate.cpp
  engine/fit.cpp
  engine/align.cpp
  engine/render.cpp
  engine/report.cpp
  engine/refine.cpp
  engine/hierarchy.cpp)
target_include_directories(dermis_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_engine PUBLIC dermis_formats dermis_kernels TBB::tbb PRIVATE dermis_warnings embree meshoptimizer::meshoptimizer Eigen3::Eigen nlohmann_json::nlohmann_json PkgConfig::STB)

add_executable(dermis engine/cli/main.cpp engine/cli/progress.cpp)
target_link_libraries(dermis PRIVATE dermis_engine dermis_warnings CLI11::CLI11 nlohmann_json::nlohmann_json)

if(DERMIS_BUILD_BENCH)
  add_executable(dermis_bench bench/bench.cpp)
  target_link_libraries(dermis_bench PRIVATE dermis_engine dermis_warnings nlohmann_json::nlohmann_json)
  target_compile_definitions(dermis_bench PRIVATE DERMIS_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
endif()

if(DERMIS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
