// Drops a mesh, 30 cm tall, from 1 m onto the ground; it shatters where it lands, and the pieces fly
// and come to rest. Prints where each piece ends.   usage: drop_event MESH
#include <cleave/cleave.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc < 2) return 2;
  auto loaded = cleave::mesh::loadMesh(argv[1]);
  if (!loaded) return std::fprintf(stderr, "%s\n", loaded.status().message().c_str()), 1;
  auto placed = cleave::mesh::place(std::move(loaded->mesh), {.size = 0.3, .ground_height = 0.0, .drop_height = 1.0});
  if (!placed) return std::fprintf(stderr, "%s: %s\n", argv[1], placed.status().message().c_str()), 1;

  cleave::sim::EventOptions options; // glass, gravity 9.81 m/s² down z, 3 s at 60 frames per second
  options.ground = cleave::sim::EventGround{};
  auto contact = cleave::sim::firstContact(placed->mesh, options); // where and how fast it lands
  auto shatterer = cleave::Shatterer::create(std::move(placed->mesh));
  if (!contact || !shatterer) return std::fprintf(stderr, "cannot prepare %s\n", argv[1]), 1;
  // Grady's law turns the landing speed into a piece count.
  const cleave::mesh::Impact impact{.point = contact->point_on_object, .normal_speed = contact->speed};
  auto shattered = shatterer->shatter(impact);
  if (!shattered) return std::fprintf(stderr, "%s\n", shattered.status().message().c_str()), 1;
  const auto fragments = cleave::sim::toEventFragments(std::move(shattered).value());
  auto event = cleave::sim::simulateEvent(fragments.fragments, shatterer->object(), options);
  if (!event) return std::fprintf(stderr, "%s\n", event.status().message().c_str()), 1;

  std::printf("landed at %.3f s at %.3f m/s; %zu fragments in %zu pieces, %s\n", event->contact_time,
              event->contact_speed, fragments.fragments.size(), event->clusters, event->at_rest ? "at rest" : "moving");
  for (std::size_t i = 0; i < event->final_pose.size(); ++i) {
    const auto& p = event->final_pose[i].position;
    std::printf("fragment %zu (piece %u): %.4f %.4f %.4f m\n", i, event->piece[i], p.x(), p.y(), p.z());
  }
  return 0;
}
