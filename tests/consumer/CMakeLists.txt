# A project outside cleave that uses it only through find_package(cleave).
cmake_minimum_required(VERSION 3.25)
project(cleave_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(cleave 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE cleave::cleave)
