cmake_minimum_required(VERSION 3.13)
project(winded_runtime C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
option(WINDED_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(WINDED_FUZZ "Build the libFuzzer harness (clang)" OFF)
option(WINDED_FLOAT32 "Mechanics state and arithmetic in float (docs/runtime.md states the bound against the double reference)" OFF)
option(WINDED_WERROR "Warnings are errors (tests/test_runtime_portability.py builds with it)" OFF)

# -ffp-contract=off: no fused multiply-adds, so results match the Python reference (numpy does
# not fuse) on every architecture
if(MSVC)
  # MSVC (docs/runtime.md, "Windows": checked with clang in MSVC mode and built with mingw-w64, not
  # with MSVC itself): /fp:precise does not contract into fused multiply-adds (Visual Studio 2022);
  # the C runtime has the math functions (no libm)
  set(WINDED_WARN /W3)
  set(WINDED_FLAGS /fp:precise)
  set(WINDED_LIBM)
else()
  set(WINDED_WARN -Wall -Wextra)
  # -fno-math-errno: sqrt becomes one instruction the vectorizer can use (the library never reads
  # errno; results are the same, sqrt is correctly rounded).  -fno-trapping-math: the lane loops
  # may compute values they then drop (no FP traps are enabled; it allows no reassociation, the
  # values do not change; clang's default).
  set(WINDED_FLAGS -ffp-contract=off -fno-math-errno -fno-trapping-math -fvisibility=hidden -fopenmp-simd -DWD_OPENMP_SIMD)
  set(WINDED_LIBM m)
endif()
if(WINDED_WERROR)
  if(MSVC)
    list(APPEND WINDED_WARN /WX)
  else()
    list(APPEND WINDED_WARN -Werror)
  endif()
endif()
# the library: the warnings every target gets, then its own code-generation flags
set(WINDED_FLAGS ${WINDED_WARN} ${WINDED_FLAGS})
# mingw-w64: its own C99 printf family (msvcrt.dll's knows no %zu, which the error messages use;
# MSVC's UCRT does)
if(MINGW)
  add_compile_definitions(__USE_MINGW_ANSI_STDIO=1)
endif()
if(WINDED_FLOAT32)
  add_compile_definitions(WINDED_FLOAT32)
endif()
# the AVX2 clones of the crowd kernel (wd_body.c, target_clones) need ELF's ifunc: not on Windows
# (MinGW) or macOS (Mach-O), where the kernel is built once (the Unity plugins, engines/unity/)
if(NOT CMAKE_SYSTEM_NAME STREQUAL "Linux")
  add_compile_definitions(WD_NO_CLONES)
else()
  # madvise and MADV_HUGEPAGE in strict C11 (a large crowd asks for transparent huge pages,
  # wd_pipeline.c); without it the crowd is the same, on 4 KB pages
  set_source_files_properties(src/wd_pipeline.c PROPERTIES COMPILE_DEFINITIONS _DEFAULT_SOURCE)
endif()
if(WINDED_SANITIZE)
  list(APPEND WINDED_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

set(WINDED_SOURCES src/wd_core.c src/wd_body.c src/wd_pipeline.c src/wd_model.c)
add_library(winded SHARED ${WINDED_SOURCES})
target_include_directories(winded PUBLIC include)
target_compile_options(winded PRIVATE ${WINDED_FLAGS})
target_compile_definitions(winded PRIVATE WINDED_BUILD_SHARED)
target_link_libraries(winded PRIVATE ${WINDED_LIBM})

add_library(winded_static STATIC ${WINDED_SOURCES})
target_include_directories(winded_static PUBLIC include)
target_compile_options(winded_static PRIVATE ${WINDED_FLAGS})
target_link_libraries(winded_static PUBLIC ${WINDED_LIBM})

enable_testing()
add_executable(test_winded tests/test_winded.c)
target_link_libraries(test_winded winded_static)
target_compile_options(test_winded PRIVATE ${WINDED_WARN})
add_test(NAME api COMMAND test_winded)

add_executable(bvh_character examples/bvh_character.c)
target_link_libraries(bvh_character winded_static)

add_executable(bench_winded tests/bench_winded.c)
target_link_libraries(bench_winded winded_static)

if(WINDED_FUZZ)
  add_executable(fuzz_loaders fuzz/fuzz_loaders.c ${WINDED_SOURCES})
  target_include_directories(fuzz_loaders PRIVATE include)
  target_compile_options(fuzz_loaders PRIVATE -fsanitize=fuzzer,address,undefined -ffp-contract=off)
  target_link_options(fuzz_loaders PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_loaders m)
endif()
