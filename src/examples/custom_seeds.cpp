// A seed pattern of one's own: seeds on the layers of a brick bond through the object's box (rows
// offset by half a brick), so that it breaks into brick-like cells. Prints the cells and the volumes.
//   usage: custom_seeds MESH [BRICKS ALONG X]
#include <cleave/mesh/io.hpp>
#include <cleave/shatterer.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) return 2;
  auto loaded = cleave::mesh::loadMesh(argv[1]);
  if (!loaded) return std::fprintf(stderr, "%s\n", loaded.status().message().c_str()), 1;
  auto shatterer = cleave::Shatterer::create(std::move(loaded->mesh));
  if (!shatterer) return std::fprintf(stderr, "%s\n", shatterer.status().message().c_str()), 1;

  const int along = argc > 2 ? std::atoi(argv[2]) : 4;
  const cleave::mesh::Aabb box = cleave::mesh::referencedBounds(shatterer->object());
  const cleave::mesh::Vec3 brick(box.extent().x() / along, box.extent().y() / 2, box.extent().z() / (2 * along));
  std::vector<cleave::mesh::Vec3> seeds; // brick centres, every other row moved by half a brick
  for (int k = 0; k < 2 * along; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < along; ++i) {
        const double offset = (k % 2) * 0.5 * brick.x();
        seeds.push_back(box.min + cleave::mesh::Vec3((i + 0.25) * brick.x() + offset, (j + 0.5) * brick.y(),
                                                     (k + 0.5) * brick.z()));
      }
  auto shattered = shatterer->shatter(seeds); // cells without material give no fragment
  if (!shattered) return std::fprintf(stderr, "%s\n", shattered.status().message().c_str()), 1;
  double sum = 0;
  for (const auto& f : shattered->fragments) sum += f.volume;
  const double error = std::abs(sum - shatterer->volume()) / shatterer->volume();
  std::printf("%zu seeds, %zu cells, %zu fragments, volume sum %.12g of %.12g, relative error %.3g\n", seeds.size(),
              shattered->report.cells, shattered->fragments.size(), sum, shatterer->volume(), error);
  return error <= (shatterer->exact() ? 1e-9 : 1e-2) ? 0 : 1;
}
