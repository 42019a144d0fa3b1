#include "fragment_files.hpp"

#include <cleave/gltf.hpp>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstdio>
#include <filesystem>
#include <optional>

namespace cleave::detail {

namespace {

// `c` with its normals and tangents turned by `r` (a rigid body's rotation).
mesh::CornerAttributes turned(const mesh::CornerAttributes& c, const Eigen::Matrix3d& r) {
  mesh::CornerAttributes out = c;
  const Eigen::Matrix3f rf = r.cast<float>();
  for (auto& n : out.normal)
    for (int k = 0; k < 3; ++k) {
      Eigen::Map<Eigen::Vector3f> v(n.data() + 3 * k);
      v = rf * Eigen::Vector3f(v);
    }
  for (auto& t : out.tangent)
    for (int k = 0; k < 3; ++k) {
      Eigen::Map<Eigen::Vector3f> v(t.data() + 4 * k);
      v = rf * Eigen::Vector3f(v);
    }
  return out;
}

} // namespace

Result<WrittenFragmentFiles> writeFragmentFiles(const volume::ShatterResult& result,
                                                std::span<const mesh::CornerAttributes> corners,
                                                const mesh::SurfaceAttributes& attributes,
                                                const FragmentFileOptions& options, const std::filesystem::path& folder,
                                                const std::string& input) {
  const std::size_t count = result.fragments.size();
  if (!options.poses.empty() && options.poses.size() != count)
    return {ErrorCode::InvalidArgument, folder.string() + ": " + std::to_string(options.poses.size()) + " poses for " +
                                            std::to_string(count) + " fragments"};
  if (!corners.empty() && corners.size() != count)
    return {ErrorCode::InvalidArgument, folder.string() + ": " + std::to_string(corners.size()) +
                                            " attribute tables for " + std::to_string(count) + " fragments"};
  WrittenFragmentFiles out;
  // The asset's textures, and the fracture surface's, copied beside OBJ files once.
  std::vector<mesh::TextureFiles> textures;
  if (!corners.empty() && options.format == mesh::MeshFormat::Obj) {
    auto exported = mesh::exportTextures(attributes.materials, folder);
    if (!exported) return exported.status();
    textures = std::move(exported->files);
    out.extra = std::move(exported->written);
    std::size_t wanted = 0, copied = 0;
    for (std::size_t k = 0; k < textures.size(); ++k) {
      const mesh::SurfaceMaterial& m = attributes.materials[k];
      wanted += !m.base_colour_texture.empty() + !m.normal_texture.empty() + !m.emissive_texture.empty();
      copied += !textures[k].base_colour.empty() + !textures[k].normal.empty() + !textures[k].emissive.empty();
    }
    out.note = "; " + std::to_string(copied) + " of " + std::to_string(wanted) + " textures copied beside them";
    if (copied < wanted)
      out.warnings.push_back(input + ": " + std::to_string(wanted - copied) +
                             " textures are missing or embedded in a format OBJ cannot name; those materials keep "
                             "their colour");
  }
  if (!corners.empty()) out.note = "; " + mesh::describe(attributes) + " carried" + out.note;
  std::string interior_file;
  if (!options.interior_texture.empty() && options.format == mesh::MeshFormat::Obj) {
    mesh::SurfaceMaterial interior;
    interior.base_colour_texture.file = options.interior_texture;
    auto copied = mesh::exportTextures(std::span<const mesh::SurfaceMaterial>(&interior, 1), folder);
    if (!copied) return copied.status();
    interior_file = copied->files.front().base_colour;
    for (auto& f : copied->written) out.extra.push_back(std::move(f));
    if (interior_file.empty())
      out.warnings.push_back(options.interior_texture.string() + ": the interior texture was not found; not used");
  }
  out.files.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    char name[64];
    std::snprintf(name, sizeof name, "fragment_%04zu%s", i, mesh::extensionOf(options.format));
    out.files[i] = folder / name;
  }
  std::vector<Status> saved(count);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const volume::ShatterFragment& sf = result.fragments[i];
      const mesh::Fragment& fr = sf.fragment;
      const mesh::TriangleMesh* m = &fr.mesh;
      const mesh::CornerAttributes* c = corners.empty() ? nullptr : &corners[i];
      mesh::Vec3 centroid = sf.mass.centroid;
      std::optional<mesh::TriangleMesh> moved;
      std::optional<mesh::CornerAttributes> moved_corners;
      if (!options.poses.empty()) {
        const Eigen::Matrix3d rot = options.poses[i].rotation.normalized().toRotationMatrix();
        moved = fr.mesh;
        for (mesh::Vec3& v : moved->vertices) v = rot * (v - sf.mass.centroid) + options.poses[i].position;
        m = &*moved;
        centroid = options.poses[i].position;
        if (c) c = &moved_corners.emplace(turned(*c, rot));
      }
      if (options.format == mesh::MeshFormat::Glb) {
        const GltfFragment g{m, fr.cap, fr.uv, centroid, c};
        GltfOptions go;
        go.materials = attributes.materials;
        go.cap_colour = options.interior_colour;
        go.cap_texture = options.interior_texture;
        saved[i] = writeGlb(std::span<const GltfFragment>(&g, 1), {}, out.files[i], go);
      } else {
        mesh::FragmentLook look;
        look.corners = c;
        look.materials = attributes.materials;
        look.texture_files = textures;
        look.cap = fr.cap;
        look.cap_uv = fr.uv;
        look.cap_colour = options.interior_colour;
        look.cap_texture_file = interior_file;
        saved[i] = mesh::saveFragment(*m, out.files[i], options.format, options.frame, look);
      }
    }
  });
  for (const Status& s : saved)
    if (!s) return s;
  if (options.format == mesh::MeshFormat::Obj)
    for (const std::filesystem::path& f : out.files)
      out.extra.push_back(std::filesystem::path(f).replace_extension(".mtl"));
  return out;
}

} // namespace cleave::detail
