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
option(DERMIS_FUZZ "Build the libFuzzer targets fuzz_* (CXX=clang++; ASan and UBSan included)" OFF)

find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(draco REQUIRED)
find_package(zstd REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
pkg_check_modules(ARCHIVE REQUIRED IMPORTED_TARGET libarchive)  # Debian's libarchive-dev: archives read in place (batch)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)    # Debian's libxxhash-dev: input identities (batch ledger)  # Debian's libstb-dev: stb_image(_write), stb_easy_font

add_library(dermis_warnings INTERFACE)
target_compile_options(dermis_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
# No fused multiply-adds, whatever -march a packager adds: kernels that must agree bit for bit
# (the sparse last level and the whole subdivision, a rebuild and its capture) round the same way.
target_compile_options(dermis_warnings INTERFACE -ffp-contract=off)
if(DERMIS_SANITIZE)
  target_compile_options(dermis_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(dermis_warnings INTERFACE -fsanitize=address,undefined)
endif()
if(DERMIS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DERMIS_FUZZ needs clang's libFuzzer: configure with CXX=clang++ (scripts/fuzz.sh does)")
  endif()
  target_compile_options(dermis_warnings INTERFACE -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                                                   -fno-sanitize-recover=undefined)
  target_link_options(dermis_warnings INTERFACE -fsanitize=address,undefined)
endif()

# kernels: pure geometry on caller-owned arrays. No I/O, no logging, no global state.
add_library(dermis_kernels
  kernels/normals.cpp
  kernels/mapping.cpp
  kernels/loop_subdivision.cpp
  kernels/sparse_subdivision.cpp
  kernels/metrics.cpp
  kernels/mesh_stats.cpp
  kernels/border.cpp
  kernels/rbf.cpp
  kernels/transform.cpp)
target_include_directories(dermis_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_kernels PRIVATE dermis_warnings Eigen3::Eigen)

# formats: readers and writers on byte views, plus thin file wrappers.
add_library(dermis_formats
  formats/interrupt.cpp
  formats/error.cpp
  formats/byte_source.cpp
  formats/atomic_file.cpp
  formats/archive.cpp
  formats/zstd_frame.cpp
  formats/ply.cpp
  formats/obj.cpp
  formats/stl.cpp
  formats/drc.cpp
  formats/mesh_io.cpp
  formats/skin.cpp
  formats/skin_connectivity.cpp
  formats/skin_mesh.cpp
  formats/skin_positions.cpp
  formats/checksum.cpp
  formats/mesh_stream.cpp
  formats/landmarks.cpp
  formats/detail.cpp)
target_include_directories(dermis_formats PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_formats PUBLIC dermis_kernels PRIVATE dermis_warnings draco::draco zstd::libzstd_shared PkgConfig::ARCHIVE meshoptimizer::meshoptimizer ZLIB::ZLIB)

# engine: the library behind the program, one folder per concern. It starts no threads of its
# own (TBB's workers do the parallel work) and reads no environment variables.
add_library(dermis_engine
  engine/spatial/triangle_scene.cpp
  engine/spatial/surface_query.cpp
  engine/spatial/compare.cpp
  engine/spatial/triangle_bins.cpp
  engine/skin/candidate_grid.cpp
  engine/skin/control.cpp
  engine/skin/mapping.cpp
  engine/skin/grid_search.cpp
  engine/skin/nearest_fallback.cpp
  engine/skin/sweep.cpp
  engine/skin/record_store.cpp
  engine/skin/hole_support.cpp
  engine/skin/hole_fill.cpp
  engine/skin/parameterize.cpp
  engine/skin/reconstruct.cpp
  engine/skin/mesh_records.cpp
  engine/skin/capture.cpp
  engine/mesh/simplify.cpp
  engine/mesh/generate.cpp
  engine/face/fit.cpp
  engine/face/landmarks.cpp
  engine/face/refine.cpp
  engine/face/detail.cpp
  engine/face/hierarchy.cpp
  engine/face/applications.cpp
  engine/pictures/render.cpp
  engine/pictures/preview.cpp
  engine/pictures/report.cpp
  engine/pictures/manifest.cpp
  engine/batch/items.cpp
  engine/batch/ledger.cpp
  engine/batch/run.cpp
  engine/batch/slurm.cpp)
target_include_directories(dermis_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_engine PUBLIC dermis_formats dermis_kernels TBB::tbb PRIVATE dermis_warnings embree meshoptimizer::meshoptimizer Eigen3::Eigen nlohmann_json::nlohmann_json PkgConfig::STB PkgConfig::XXHASH)

# process: what belongs to a program, not to the library (malloc tunables by re-exec, the heap
# warmer thread, signal handlers, the progress bar); linked by dermis and dermis_bench.
add_library(dermis_process
  engine/process/huge_pages.cpp
  engine/process/heap_warmer.cpp
  engine/process/signals.cpp
  engine/process/progress.cpp)
target_include_directories(dermis_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dermis_process PUBLIC dermis_engine PRIVATE dermis_warnings Threads::Threads)

file(GLOB DERMIS_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/engine/cli/*.cpp)
add_executable(dermis ${DERMIS_CLI_SOURCES})
target_link_libraries(dermis PRIVATE dermis_engine dermis_process dermis_warnings CLI11::CLI11 nlohmann_json::nlohmann_json)

if(DERMIS_BUILD_BENCH)
  add_executable(dermis_bench bench/bench.cpp)
  target_link_libraries(dermis_bench PRIVATE dermis_engine dermis_process dermis_warnings nlohmann_json::nlohmann_json)
  target_compile_definitions(dermis_bench PRIVATE DERMIS_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
endif()

if(DERMIS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DERMIS_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
