// Shatters a mesh file into pieces and prints each fragment's volume and mass, then their sum against
// the object's volume.   usage: shatter_volumes MESH [PIECES]
#include <cleave/mesh/io.hpp>
#include <cleave/shatterer.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: shatter_volumes MESH [PIECES]\n");
    return 2;
  }
  auto loaded = cleave::mesh::loadMesh(argv[1]); // any soup: OBJ, glTF, PLY, STL, OFF, ...
  if (!loaded) {
    std::fprintf(stderr, "%s\n", loaded.status().message().c_str()); // one line naming the file
    return 1;
  }
  cleave::ShatterSettings settings; // glass, the CLI's repair and level-set policy
  settings.name = argv[1];
  auto shatterer = cleave::Shatterer::create(std::move(loaded->mesh), settings);
  if (!shatterer) {
    std::fprintf(stderr, "%s\n", shatterer.status().message().c_str());
    return 1;
  }
  cleave::SeedSettings seeds;
  seeds.count = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 20;
  auto shattered = shatterer->shatter(seeds); // uniform seeds inside the object
  if (!shattered) {
    std::fprintf(stderr, "%s\n", shattered.status().message().c_str());
    return 1;
  }
  double sum = 0;
  for (const auto& f : shattered->fragments) {
    std::printf("fragment of cell %u: volume %.9g, mass %.6g\n", f.cell, f.volume, f.mass.mass);
    sum += f.volume;
  }
  const double error = std::abs(sum - shatterer->volume()) / shatterer->volume();
  std::printf("%zu fragments, volume sum %.12g, object %.12g (%s), relative error %.3g\n", shattered->fragments.size(),
              sum, shatterer->volume(), shatterer->exact() ? "divergence volume" : "level-set volume", error);
  return error <= (shatterer->exact() ? 1e-9 : 1e-2) ? 0 : 1;
}
