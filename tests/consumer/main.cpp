// Loads a mesh through the installed cleave and prints its volume; exits 1 on any failure.
#include <cleave/inspect.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/sim/material.hpp>
#include <cleave/volume/winding_number.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc < 2) return 1;
  auto loaded = cleave::mesh::loadMesh(argv[1]);
  if (!loaded) {
    std::fprintf(stderr, "%s\n", loaded.status().message().c_str());
    return 1;
  }
  auto mass = cleave::mesh::massProperties(loaded->mesh, 1000.0);
  cleave::volume::WindingNumber w(loaded->mesh);
  const auto glass = cleave::sim::materialPreset("glass");
  if (!mass || !glass) return 1;
  std::printf("volume %.6f winding %.3f\n", mass->volume, w(mass->centroid));
  return w(mass->centroid) > 0.5 ? 0 : 1;
}
