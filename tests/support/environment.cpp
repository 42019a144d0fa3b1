// Linked into every test program: the corpora that scenes name ("cgal:", "assimp:") are read from the
// build tree's copy, set here before main, so that no test writes into the user's cache folder. The
// cache path itself is tested with its own folder (test_scene.cpp, CgalCorpus).
#include <cstdlib>

namespace {
const bool corpora_set = [] {
  setenv("CLEAVE_CGAL_MESHES", CLEAVE_CGAL_MESHES, 0);
  setenv("CLEAVE_ASSIMP_MODELS", CLEAVE_ASSIMP_MODELS, 0);
  return true;
}();
} // namespace
