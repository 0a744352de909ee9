# libFuzzer targets, one per reader: cmake -DDERMIS_FUZZ=ON with CXX=clang++ (scripts/fuzz.sh).
set(DERMIS_FUZZ_TARGETS ply obj stl drc skin detail landmarks)
foreach(t ${DERMIS_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_link_libraries(fuzz_${t} PRIVATE dermis_formats dermis_warnings)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  list(APPEND DERMIS_FUZZ_EXECUTABLES fuzz_${t})
endforeach()
add_custom_target(fuzz_all DEPENDS ${DERMIS_FUZZ_EXECUTABLES})
