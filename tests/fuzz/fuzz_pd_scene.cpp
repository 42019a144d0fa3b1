// libFuzzer target: the peridynamics scene parser (`cleave pd SCENE`), up to the lattice and the
// memory budget, without running the solver. Every input is accepted or refused in one line that
// names the file.
#include <cleave/pd_job.hpp>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

// "cgal:" meshes come from the build's copy of the corpus, never from the tarball: scanning it for a
// name it lacks takes 0.3 s, which would stall the fuzzer, and extracting would write the cache.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  setenv("CLEAVE_CGAL_MESHES", CLEAVE_CGAL_MESHES, 0);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::filesystem::path path =
      std::filesystem::temp_directory_path() / ("cleave-fuzz-" + std::to_string(::getpid()) + "-pd.json");
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
  }
  const cleave::Status checked = cleave::checkPdScene(path);
  std::filesystem::remove(path);
  if (!checked) {
    const std::string& m = checked.message();
    if (m.rfind(path.string(), 0) != 0 || m.find('\n') != std::string::npos) {
      std::fprintf(stderr, "a failure that does not start with the file's name or spans lines: %s\n", m.c_str());
      std::abort();
    }
  }
  return 0;
}
