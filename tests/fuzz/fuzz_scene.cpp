// libFuzzer target: the scene parser (`cleave run SCENE`). Every input either gives a scene or one
// line that names the file; a scene never holds a number that is not finite.
#include <cleave/scene.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

// "cgal:" meshes come from the build's copy of the corpus, never from the tarball: scanning it for a
// name it lacks takes 0.3 s, which would stall the fuzzer, and extracting would write the cache.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  setenv("CLEAVE_CGAL_MESHES", CLEAVE_CGAL_MESHES, 0);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto scene = cleave::parseScene(text, "fuzz.json");
  if (!scene) {
    const std::string& m = scene.status().message();
    if (m.rfind("fuzz.json", 0) != 0 || m.find('\n') != std::string::npos) {
      std::fprintf(stderr, "a failure that does not start with the file's name or spans lines: %s\n", m.c_str());
      std::abort();
    }
    return 0;
  }
  const cleave::Scene& s = *scene;
  const bool finite = std::isfinite(s.duration) && std::isfinite(s.frame_rate) && s.gravity.allFinite() &&
                      s.velocity.allFinite() && s.position.allFinite() && std::isfinite(s.sigma_relative);
  if (!finite) {
    std::fprintf(stderr, "a parsed scene holds a number that is not finite\n");
    std::abort();
  }
  return 0;
}
