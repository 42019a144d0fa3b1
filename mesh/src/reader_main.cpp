// cleave-reader: the process in which loadMesh runs assimp (see detail::readerHelperMain).
#include <cleave/mesh/detail/internal.hpp>

int main(int argc, char** argv) { return cleave::mesh::detail::readerHelperMain(argc, argv); }
