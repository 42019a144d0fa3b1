# cleave's examples: a project outside cleave that uses it only through find_package(cleave), as an
# application would. The test suite builds and runs them against an installed copy (install_consumer).
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=/where/cleave/is/installed
cmake_minimum_required(VERSION 3.25)
project(cleave_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(cleave 0.1 REQUIRED)
foreach(example shatter_volumes drop_event custom_seeds)
  add_executable(${example} ${example}.cpp)
  target_link_libraries(${example} PRIVATE cleave::cleave)
endforeach()
