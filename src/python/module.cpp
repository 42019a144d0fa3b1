// cleave's Python module (cleave._cleave; the package cleave re-exports it). Meshes and fragments are
// C++ objects whose arrays numpy sees in place: `vertices`, `faces` and the rest are views into the
// object's own memory, kept alive by it, so reading them copies nothing. Every long call releases the
// GIL and takes a progress callable that can cancel. Errors are cleave.Error with cleave's one-line
// message (cleave.Cancelled when the callable asked to stop).
#include <cleave/cleave.hpp>
#include <cleave/gltf.hpp>
#include <cleave/inspect.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/scene.hpp>
#include <cleave/volume/level_set.hpp>

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace pybind11::literals;

namespace {

using cleave::ErrorCode;
using cleave::Status;
using cleave::mesh::Vec3;

// The Python exception types, created once at import.
PyObject* g_error = nullptr;
PyObject* g_cancelled = nullptr;

const char* codeName(ErrorCode code) {
  switch (code) {
  case ErrorCode::Ok:
    return "ok";
  case ErrorCode::NotFound:
    return "not_found";
  case ErrorCode::UnsupportedFormat:
    return "unsupported_format";
  case ErrorCode::ParseError:
    return "parse_error";
  case ErrorCode::EmptyMesh:
    return "empty_mesh";
  case ErrorCode::NonFiniteInput:
    return "non_finite_input";
  case ErrorCode::InvalidArgument:
    return "invalid_argument";
  case ErrorCode::IoError:
    return "io_error";
  case ErrorCode::Degenerate:
    return "degenerate";
  case ErrorCode::Cancelled:
    return "cancelled";
  }
  return "unknown";
}

// Raises cleave.Error (or cleave.Cancelled) with the status's message; its `code` attribute names the
// ErrorCode. Needs the GIL.
[[noreturn]] void raise(const Status& status) {
  PyObject* type = status.code() == ErrorCode::Cancelled ? g_cancelled : g_error;
  py::object error = py::reinterpret_steal<py::object>(PyObject_CallFunction(type, "s", status.message().c_str()));
  if (!error) throw py::error_already_set();
  error.attr("code") = codeName(status.code());
  PyErr_SetObject(type, error.ptr());
  throw py::error_already_set();
}

template <class T> T take(cleave::Result<T>&& result) {
  if (!result) raise(result.status());
  return std::move(result).value();
}

// The caller's progress callable, wrapped for code that runs without the GIL, possibly on a worker
// thread. It takes the GIL for each call. An exception in the callable, or a pending KeyboardInterrupt
// (checked at every report, callable or not), cancels the call; `rethrow` then raises it. A Shatterer
// keeps its bridge for its life (its stages report through it) and points it at each call's callable.
class ProgressBridge : public std::enable_shared_from_this<ProgressBridge> {
public:
  explicit ProgressBridge(py::object callable) : callable_(std::move(callable)) {}
  ProgressBridge(const ProgressBridge&) = delete;
  ProgressBridge& operator=(const ProgressBridge&) = delete;
  ~ProgressBridge() {
    if (error_) {
      py::gil_scoped_acquire gil;
      error_.reset();
    }
  }

  void set(py::object callable) { callable_ = std::move(callable); }

  /// A Progress that reaches this bridge; it keeps the bridge alive as long as it lives itself.
  cleave::Progress progress() {
    std::shared_ptr<ProgressBridge> self = shared_from_this();
    return [self](std::string_view stage, double fraction) { return self->report(stage, fraction); };
  }

  // With the GIL: raises what the callable raised, if anything.
  void rethrow() {
    if (!error_) return;
    std::unique_ptr<py::error_already_set> e = std::move(error_);
    throw std::move(*e);
  }

private:
  bool report(std::string_view stage, double fraction) {
    py::gil_scoped_acquire gil;
    if (error_) return false;
    if (PyErr_CheckSignals() != 0) {
      error_ = std::make_unique<py::error_already_set>();
      return false;
    }
    if (callable_.is_none()) return true;
    try {
      py::object answer = callable_(py::str(stage.data(), stage.size()), fraction);
      return answer.is_none() || answer.cast<bool>();
    } catch (py::error_already_set& e) {
      error_ = std::make_unique<py::error_already_set>(std::move(e));
    } catch (const std::exception& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
      error_ = std::make_unique<py::error_already_set>();
    }
    return false;
  }

  py::object callable_;
  std::unique_ptr<py::error_already_set> error_;
};

std::shared_ptr<ProgressBridge> bridgeFor(py::object callable) {
  return std::make_shared<ProgressBridge>(std::move(callable));
}

// Runs `work` without the GIL, then raises the callable's own exception before cleave's status.
template <class F> auto withoutGil(ProgressBridge& bridge, F&& work) {
  std::optional<decltype(work())> out;
  {
    py::gil_scoped_release release;
    out.emplace(work());
  }
  bridge.rethrow();
  return take(std::move(*out));
}

// ---- numpy views -----------------------------------------------------------------------------------

template <class Row> struct ElementOf {
  using type = Row;
  static constexpr std::size_t size = 1;
};
template <class T, std::size_t N> struct ElementOf<std::array<T, N>> {
  using type = T;
  static constexpr std::size_t size = N;
};
template <> struct ElementOf<Vec3> {
  using type = double;
  static constexpr std::size_t size = 3;
};

// A read-write view of the rows of `v` (shape (rows, *inner)), owned by `owner`, which keeps the
// memory alive. `As` reinterprets the element type (bool for uint8 flags).
template <class Row, class As = typename ElementOf<Row>::type>
py::array view(const std::vector<Row>& v, std::vector<py::ssize_t> inner, const py::object& owner) {
  static_assert(sizeof(Row) == ElementOf<Row>::size * sizeof(As), "rows must be packed elements");
  std::vector<py::ssize_t> shape{py::ssize_t(v.size())};
  shape.insert(shape.end(), inner.begin(), inner.end());
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = sizeof(As);
  for (std::size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  if (v.empty()) return py::array(py::dtype::of<As>(), shape, strides);
  return py::array(py::dtype::of<As>(), shape, strides, reinterpret_cast<const As*>(v.data()), owner);
}

py::array vec3(const Vec3& v) { return py::array_t<double>(3, v.data()); }
py::array mat3(const Eigen::Matrix3d& m) {
  py::array_t<double> out({3, 3});
  auto r = out.mutable_unchecked<2>();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = m(i, j);
  return out;
}

Vec3 toVec3(const py::handle& value, const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
  if (!a || a.size() != 3) throw py::value_error(std::string(what) + " must be 3 numbers");
  const Vec3 v(a.at(0), a.at(1), a.at(2));
  if (!v.allFinite()) throw py::value_error(std::string(what) + " must be finite");
  return v;
}

// Rows of 3 doubles from any array-like of shape (n, 3).
std::vector<Vec3> toPoints(const py::handle& value, const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
  if (!a || a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error(std::string(what) + " must be an array of shape (n, 3)");
  std::vector<Vec3> out(std::size_t(a.shape(0)));
  if (!out.empty()) std::memcpy(out.data()->data(), a.data(), out.size() * sizeof(Vec3));
  return out;
}

// ---- the mesh --------------------------------------------------------------------------------------

// A mesh as Python holds it: the triangles, and what the file said about its surface.
struct PyMesh {
  cleave::mesh::TriangleMesh mesh;
  cleave::mesh::SurfaceAttributes attributes;
  std::optional<cleave::mesh::LoadReport> report;
  std::string name = "mesh";
};

py::dict loadReportDict(const cleave::mesh::LoadReport& r) {
  py::list parts;
  for (const auto& p : r.parts)
    parts.append(py::dict("name"_a = p.name, "first_triangle"_a = p.first_triangle, "triangles"_a = p.triangle_count));
  return py::dict("reader"_a = r.reader, "format"_a = r.format, "faces_read"_a = r.faces_read,
                  "polygons_triangulated"_a = r.polygons_triangulated,
                  "non_surface_faces_skipped"_a = r.non_surface_faces_skipped,
                  "exact_duplicates_merged"_a = r.exact_duplicates_merged, "parts"_a = parts, "up"_a = r.frame.upName(),
                  "metres_per_unit"_a = r.frame.metres_per_unit, "notes"_a = r.notes);
}

py::object texturePath(const cleave::mesh::TextureRef& t) {
  if (!t.file.empty()) return py::str(t.file);
  if (!t.bytes.empty()) return py::bytes(reinterpret_cast<const char*>(t.bytes.data()), t.bytes.size());
  return py::none();
}

py::list materialList(const std::vector<cleave::mesh::SurfaceMaterial>& materials) {
  py::list out;
  for (const auto& m : materials)
    out.append(py::dict("name"_a = m.name, "base_colour"_a = m.base_colour, "metallic"_a = m.metallic,
                        "roughness"_a = m.roughness, "emissive"_a = m.emissive, "double_sided"_a = m.double_sided,
                        "base_colour_texture"_a = texturePath(m.base_colour_texture),
                        "normal_texture"_a = texturePath(m.normal_texture), "uv_set"_a = m.base_colour_texture.uv_set));
  return out;
}

// Per-face attributes are stored only when the file had them; an absent one reads as None.
template <class Row>
py::object optionalView(const std::vector<Row>& v, std::vector<py::ssize_t> inner, const py::object& owner) {
  if (v.empty()) return py::none();
  return view(v, std::move(inner), owner);
}

std::shared_ptr<PyMesh> meshFromArrays(const py::handle& vertices, const py::handle& faces, const std::string& name) {
  auto out = std::make_shared<PyMesh>();
  out->name = name;
  out->mesh.vertices = toPoints(vertices, "vertices");
  auto f = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(faces);
  if (!f || f.ndim() != 2 || f.shape(1) != 3) throw py::value_error("faces must be an integer array of shape (m, 3)");
  const auto r = f.unchecked<2>();
  const auto n = std::int64_t(out->mesh.vertices.size());
  out->mesh.triangles.resize(std::size_t(f.shape(0)));
  for (py::ssize_t t = 0; t < f.shape(0); ++t)
    for (int k = 0; k < 3; ++k) {
      if (r(t, k) < 0 || r(t, k) >= n)
        raise({ErrorCode::InvalidArgument, name + ": face " + std::to_string(t) + " refers to vertex " +
                                               std::to_string(r(t, k)) + " of " + std::to_string(n)});
      out->mesh.triangles[std::size_t(t)][k] = std::uint32_t(r(t, k));
    }
  out->mesh.source.resize(out->mesh.triangles.size());
  for (std::size_t t = 0; t < out->mesh.source.size(); ++t) out->mesh.source[t] = std::uint32_t(t);
  if (!cleave::mesh::isStructurallyValid(out->mesh))
    raise({ErrorCode::NonFiniteInput, name + ": a vertex coordinate is NaN or infinite"});
  return out;
}

// UVs and material ids per triangle corner, as an application holds them (Blender's loop triangles).
void addAttributes(PyMesh& out, const py::object& uvs, const py::object& material_ids, const py::object& materials) {
  if (uvs.is_none() && material_ids.is_none()) return;
  const std::size_t m = out.mesh.triangleCount();
  auto& a = out.attributes;
  a.corners.resize(m);
  for (std::size_t t = 0; t < m; ++t)
    for (int k = 0; k < 3; ++k) a.corners[t][k] = out.mesh.vertices[out.mesh.triangles[t][k]];
  if (!uvs.is_none()) {
    auto u = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(uvs);
    if (!u || u.ndim() != 3 || std::size_t(u.shape(0)) != m || u.shape(1) != 3 || u.shape(2) != 2)
      raise({ErrorCode::InvalidArgument, out.name + ": uvs must be of shape (" + std::to_string(m) + ", 3, 2)"});
    a.uv.assign(1, std::vector<std::array<float, 6>>(m));
    std::memcpy(a.uv[0].data(), u.data(), m * sizeof(std::array<float, 6>));
    for (const auto& face : a.uv[0])
      for (float x : face)
        if (!std::isfinite(x)) raise({ErrorCode::NonFiniteInput, out.name + ": a UV is NaN or infinite"});
  }
  std::size_t count = 0;
  if (!material_ids.is_none()) {
    auto ids = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(material_ids);
    if (!ids || ids.ndim() != 1 || std::size_t(ids.shape(0)) != m)
      raise({ErrorCode::InvalidArgument, out.name + ": material_ids must be of shape (" + std::to_string(m) + ",)"});
    a.material.resize(m);
    for (std::size_t t = 0; t < m; ++t) {
      const std::int64_t id = ids.at(py::ssize_t(t));
      if (id < 0 || id >= 65536)
        raise({ErrorCode::InvalidArgument, out.name + ": material id " + std::to_string(id) + " is not in 0 to 65535"});
      a.material[t] = std::uint32_t(id);
      count = std::max(count, std::size_t(id) + 1);
    }
  }
  std::vector<std::string> names;
  if (!materials.is_none()) names = materials.cast<std::vector<std::string>>();
  if (!materials.is_none() && names.size() < count)
    raise({ErrorCode::InvalidArgument, out.name + ": material id " + std::to_string(count - 1) + " but " +
                                           std::to_string(names.size()) + " material names"});
  for (std::size_t i = 0; i < std::max(count, names.size()); ++i) {
    cleave::mesh::SurfaceMaterial sm;
    sm.name = i < names.size() ? names[i] : "material " + std::to_string(i);
    a.materials.push_back(std::move(sm));
  }
}

// ---- fragments -------------------------------------------------------------------------------------

struct PyFragment {
  cleave::volume::ShatterFragment data;
  cleave::mesh::Vec3 seed = Vec3::Zero();
  std::optional<cleave::mesh::CornerAttributes> corners; ///< when the object carried attributes
  std::vector<cleave::mesh::SurfaceMaterial> materials;  ///< the object's, for `material_ids`
};

std::vector<std::shared_ptr<PyFragment>> fragmentsOf(cleave::volume::ShatterResult result,
                                                     const cleave::mesh::SurfaceAttributes* attributes) {
  std::vector<cleave::mesh::CornerAttributes> corners;
  if (attributes) corners = cleave::sampleAttributes(result, *attributes);
  std::vector<std::shared_ptr<PyFragment>> out;
  for (std::size_t i = 0; i < result.fragments.size(); ++i) {
    auto f = std::make_shared<PyFragment>();
    f->data = std::move(result.fragments[i]);
    if (f->data.cell < result.cell_seeds.size()) f->seed = result.cell_seeds[f->data.cell];
    if (i < corners.size()) {
      f->corners = std::move(corners[i]);
      f->materials = attributes->materials;
    }
    out.push_back(std::move(f));
  }
  return out;
}

// ---- settings from keywords ------------------------------------------------------------------------

cleave::sim::Material materialFrom(const py::object& material) {
  if (material.is_none()) return cleave::sim::Material{};
  if (py::isinstance<py::str>(material)) return take(cleave::sim::materialPreset(material.cast<std::string>()));
  if (py::isinstance<py::dict>(material)) {
    py::dict d = material.cast<py::dict>();
    cleave::sim::Material m;
    if (d.contains("preset")) m = take(cleave::sim::materialPreset(d["preset"].cast<std::string>()));
    for (auto item : d) {
      const std::string key = item.first.cast<std::string>();
      if (key == "preset") continue;
      if (key == "name")
        m.name = item.second.cast<std::string>();
      else if (key == "bulk_modulus")
        m.bulk_modulus = item.second.cast<double>();
      else if (key == "fracture_energy")
        m.fracture_energy = item.second.cast<double>();
      else if (key == "density")
        m.density = item.second.cast<double>();
      else if (key == "horizon_factor")
        m.horizon_factor = item.second.cast<double>();
      else if (key == "stretch_spread")
        m.stretch_spread = item.second.cast<double>();
      else if (key == "compression_alpha")
        m.compression_alpha = item.second.cast<double>();
      else if (key == "fragment_friction")
        m.fragment_friction = item.second.cast<double>();
      else
        raise({ErrorCode::InvalidArgument, "material: unknown key \"" + key + "\""});
    }
    const Status ok = cleave::sim::validate(m);
    if (!ok) raise(ok);
    return m;
  }
  throw py::type_error("material must be a preset name, a dict or None");
}

std::size_t countFrom(long long pieces) {
  if (pieces < 0) raise({ErrorCode::InvalidArgument, "pieces must be >= 0 (0: from the impact, by Grady's law)"});
  return std::size_t(pieces);
}

// The object prepared once (repaired, holes closed, level set, BSP); shattered as often as asked. Its
// stages report through `bridge`, which each call points at its own callable; `busy` keeps calls from
// two Python threads apart (taken without the GIL, so that the other's callable can still run).
struct PyShatterer {
  std::optional<cleave::Shatterer> shatterer;
  std::shared_ptr<ProgressBridge> bridge = bridgeFor(py::none());
  std::mutex busy;
  cleave::mesh::SurfaceAttributes attributes;
  bool has_attributes = false;

  template <class F> std::vector<std::shared_ptr<PyFragment>> run(F&& shatter, py::object progress) {
    bridge->set(std::move(progress));
    std::vector<std::shared_ptr<PyFragment>> out;
    std::optional<cleave::Result<cleave::volume::ShatterResult>> result;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(busy);
      result.emplace(shatter());
      if (*result) out = fragmentsOf(std::move(**result), has_attributes ? &attributes : nullptr);
    }
    bridge->set(py::none());
    bridge->rethrow();
    if (!*result) raise(result->status());
    return out;
  }
};

std::shared_ptr<PyShatterer> makeShatterer(const PyMesh& mesh, const py::object& material, double shell, int resolution,
                                           double voxel_size, bool repair, int threads, py::object progress) {
  auto out = std::make_shared<PyShatterer>();
  cleave::ShatterSettings settings;
  settings.name = mesh.name;
  settings.material = materialFrom(material);
  settings.shell = shell;
  settings.resolution = resolution;
  settings.voxel_size = voxel_size;
  settings.repair = repair;
  settings.threads = threads;
  settings.progress = out->bridge->progress();
  out->bridge->set(std::move(progress));
  out->shatterer.emplace(withoutGil(*out->bridge, [&] { return cleave::Shatterer::create(mesh.mesh, settings); }));
  out->bridge->set(py::none());
  out->attributes = mesh.attributes;
  out->has_attributes = mesh.attributes.any() && mesh.attributes.faceCount() == mesh.mesh.triangleCount();
  return out;
}

std::vector<std::shared_ptr<PyFragment>> shatterWith(PyShatterer& s, long long pieces, const py::object& impact,
                                                     std::uint64_t seed, double sigma, bool uniform,
                                                     const py::object& seeds, py::object progress) {
  if (!seeds.is_none()) {
    const std::vector<Vec3> given = toPoints(seeds, "seeds");
    return s.run([&] { return s.shatterer->shatter(given); }, std::move(progress));
  }
  cleave::SeedSettings draw;
  draw.count = countFrom(pieces);
  draw.seed = seed;
  draw.sigma_relative = sigma;
  draw.uniform = uniform;
  if (impact.is_none()) {
    if (draw.count == 0) raise({ErrorCode::InvalidArgument, "pieces must be > 0 without an impact"});
    return s.run([&] { return s.shatterer->shatter(draw); }, std::move(progress));
  }
  cleave::mesh::Impact hit;
  hit.point = toVec3(impact, "impact");
  return s.run([&] { return s.shatterer->shatter(hit, draw); }, std::move(progress));
}

// Poses per frame as arrays: positions (F, N, 3) in m, rotations (F, N, 4) as w, x, y, z since time 0.
void fillPoses(const std::vector<std::vector<cleave::sim::Pose>>& frames, std::size_t n, py::array_t<double>& positions,
               py::array_t<double>& rotations) {
  auto p = positions.mutable_unchecked<3>();
  auto q = rotations.mutable_unchecked<3>();
  for (std::size_t k = 0; k < frames.size(); ++k)
    for (std::size_t f = 0; f < n; ++f) {
      const cleave::sim::Pose pose = f < frames[k].size() ? frames[k][f] : cleave::sim::Pose{};
      for (int a = 0; a < 3; ++a) p(k, f, a) = pose.position[a];
      q(k, f, 0) = pose.rotation.w();
      q(k, f, 1) = pose.rotation.x();
      q(k, f, 2) = pose.rotation.y();
      q(k, f, 3) = pose.rotation.z();
    }
}

} // namespace

PYBIND11_MODULE(_cleave, m) {
  m.doc() = "cleave: Voronoi fracture of real triangle meshes, validated by level sets, with a "
            "peridynamic drop. Lengths are the mesh's units (metres in a scene); masses kg.";

  py::object runtime_error = py::reinterpret_borrow<py::object>(PyExc_RuntimeError);
  g_error = PyErr_NewExceptionWithDoc("cleave.Error",
                                      "A cleave call failed. str(e) is cleave's one-line message, naming the file "
                                      "and the problem; e.code names the kind (\"not_found\", \"parse_error\", ...).",
                                      runtime_error.ptr(), nullptr);
  g_cancelled =
      PyErr_NewExceptionWithDoc("cleave.Cancelled", "The progress callable returned False.", g_error, nullptr);
  m.attr("Error") = py::handle(g_error);
  m.attr("Cancelled") = py::handle(g_cancelled);
  m.attr("CAP_MATERIAL") = cleave::mesh::CornerAttributes::kCapMaterial;
  m.attr("NO_MATERIAL") = cleave::mesh::SurfaceAttributes::kNoMaterial;

  py::class_<PyMesh, std::shared_ptr<PyMesh>>(m, "Mesh",
                                              "An indexed triangle mesh, with the surface "
                                              "attributes its file carried.")
      .def(py::init([](const py::handle& vertices, const py::handle& faces, const std::string& name,
                       const py::object& uvs, const py::object& material_ids, const py::object& materials) {
             auto out = meshFromArrays(vertices, faces, name);
             addAttributes(*out, uvs, material_ids, materials);
             return out;
           }),
           "vertices"_a, "faces"_a, "name"_a = "mesh", "uvs"_a = py::none(), "material_ids"_a = py::none(),
           "materials"_a = py::none(),
           "A mesh from arrays: vertices (n, 3) of floats and faces (m, 3) of vertex indices, counter-clockwise "
           "seen from outside. Both are copied once into cleave's own arrays, which `vertices` and `faces` then "
           "show without copying. Optional surface attributes, carried onto the fragments' outer faces: `uvs` "
           "(m, 3, 2) per triangle corner, `material_ids` (m,) indices into `materials` (a list of names; "
           "default: as many as the largest id needs). Raises cleave.Error for an index out of range, a "
           "non-finite coordinate or attributes of the wrong length.")
      .def_property_readonly(
          "vertices",
          [](py::object self) {
            auto& s = self.cast<PyMesh&>();
            return view(s.mesh.vertices, {3}, self);
          },
          "(n, 3) float64 view of the vertex positions (no copy).")
      .def_property_readonly(
          "faces",
          [](py::object self) {
            auto& s = self.cast<PyMesh&>();
            return view(s.mesh.triangles, {3}, self);
          },
          "(m, 3) uint32 view of the triangles' vertex indices (no copy).")
      .def_property_readonly(
          "source",
          [](py::object self) {
            auto& s = self.cast<PyMesh&>();
            return view(s.mesh.source, {}, self);
          },
          "(m,) uint32: the face of the file each triangle came from.")
      .def_property_readonly(
          "uvs",
          [](py::object self) -> py::object {
            auto& s = self.cast<PyMesh&>();
            if (s.attributes.uv.empty()) return py::none();
            return optionalView(s.attributes.uv[0], {3, 2}, self);
          },
          "(m, 3, 2) float32: each triangle's corners' first UV set, or None.")
      .def_property_readonly(
          "uv_sets", [](py::object self) { return self.cast<PyMesh&>().attributes.uv.size(); }, "Number of UV sets.")
      .def_property_readonly(
          "normals",
          [](py::object self) {
            return optionalView(self.cast<PyMesh&>().attributes.normal, {3, 3}, self);
          },
          "(m, 3, 3) float32: each triangle's corner normals, or None.")
      .def_property_readonly(
          "material_ids",
          [](py::object self) { return optionalView(self.cast<PyMesh&>().attributes.material, {}, self); },
          "(m,) uint32: each triangle's index into `materials` (NO_MATERIAL: none), or None.")
      .def_property_readonly(
          "materials", [](const PyMesh& s) { return materialList(s.attributes.materials); },
          "The file's materials: name, base colour (linear RGBA), metallic, roughness and texture files.")
      .def_property_readonly(
          "report",
          [](const PyMesh& s) -> py::object { return s.report ? py::object(loadReportDict(*s.report)) : py::none(); },
          "What the reader found and did (None for a mesh made from arrays).")
      .def_readonly("name", &PyMesh::name)
      .def("__len__", [](const PyMesh& s) { return s.mesh.triangleCount(); })
      .def("__repr__", [](const PyMesh& s) {
        return "<cleave.Mesh " + s.name + ": " + std::to_string(s.mesh.vertexCount()) + " vertices, " +
               std::to_string(s.mesh.triangleCount()) + " triangles>";
      });

  m.def(
      "materials",
      [] {
        py::list out;
        for (const auto& mat : cleave::sim::materialPresets())
          out.append(py::dict("name"_a = mat.name, "bulk_modulus"_a = mat.bulk_modulus,
                              "fracture_energy"_a = mat.fracture_energy, "density"_a = mat.density,
                              "horizon_factor"_a = mat.horizon_factor, "fragment_friction"_a = mat.fragment_friction,
                              "source"_a = mat.source));
        return out;
      },
      "The material presets: name, bulk modulus (Pa), fracture energy (J/m²), density (kg/m³), horizon "
      "factor, the Coulomb coefficient between fragments in the per-fragment PD phase, and the source of "
      "the numbers.");

  m.def(
      "load",
      [](const std::string& path, const std::string& up, bool attributes) {
        cleave::mesh::LoadOptions options;
        options.up = up;
        options.attributes = attributes;
        auto loaded = [&] {
          py::gil_scoped_release release;
          return cleave::mesh::loadMesh(path, options);
        }();
        auto lm = take(std::move(loaded));
        auto out = std::make_shared<PyMesh>();
        out->mesh = std::move(lm.mesh);
        out->attributes = std::move(lm.attributes);
        out->report = std::move(lm.report);
        out->name = path;
        return out;
      },
      "path"_a, "up"_a = "", "attributes"_a = true,
      "Reads a mesh file (OFF, OBJ, PLY, STL, glTF, Collada, FBX and what else assimp reads), turned to "
      "cleave's z-up world from the file's own up axis (`up`, e.g. \"+y\", overrides it). With `attributes`, "
      "UVs, normals, colours and materials come along. Raises cleave.Error naming the file and the problem.");

  m.def(
      "info",
      [](const PyMesh& mesh, bool self_intersections, double density) {
        cleave::mesh::DiagnoseOptions options;
        options.check_self_intersections = self_intersections;
        cleave::mesh::MeshDiagnostics d;
        std::optional<cleave::mesh::MassProperties> mass;
        std::string why;
        {
          py::gil_scoped_release release;
          d = cleave::mesh::diagnose(mesh.mesh, options);
          if (d.closed) {
            auto mp = cleave::mesh::massProperties(mesh.mesh, density);
            if (mp)
              mass = *mp;
            else
              why = mp.status().message();
          } else {
            why = "not closed";
          }
        }
        py::dict out("vertices"_a = d.vertices, "triangles"_a = d.triangles,
                     "unreferenced_vertices"_a = d.unreferenced_vertices, "components"_a = d.components,
                     "boundary_edges"_a = d.boundary_edges, "nonmanifold_edges"_a = d.nonmanifold_edges,
                     "nonmanifold_vertices"_a = d.nonmanifold_vertices, "inconsistent_edges"_a = d.inconsistent_edges,
                     "degenerate_triangles"_a = d.degenerate_triangles, "duplicate_triangles"_a = d.duplicate_triangles,
                     "duplicate_vertices"_a = d.duplicate_vertices,
                     "self_intersecting_pairs"_a = d.self_intersecting_pairs,
                     "self_intersection_checked"_a = d.self_intersection_checked, "closed"_a = d.closed,
                     "oriented"_a = d.oriented, "signed_volume"_a = d.signed_volume, "surface_area"_a = d.surface_area,
                     "bounds_min"_a = vec3(d.bounds.min), "bounds_max"_a = vec3(d.bounds.max),
                     "weld_tolerance"_a = d.weld_tolerance);
        if (mass) {
          out["volume"] = mass->volume;
          out["mass"] = mass->mass;
          out["centroid"] = vec3(mass->centroid);
          out["inertia"] = mat3(mass->inertia);
        } else {
          out["mass_skipped"] = why;
        }
        return out;
      },
      "mesh"_a, "self_intersections"_a = true, "density"_a = 1000.0,
      "Diagnoses a mesh: edges, components, orientation, self-intersections, area and signed volume; for a "
      "closed mesh also volume, mass (density in kg per unit³), centroid and inertia about the centroid.");

  m.def(
      "repair",
      [](const PyMesh& mesh) {
        cleave::Result<cleave::mesh::RepairedMesh> r = [&] {
          py::gil_scoped_release release;
          return cleave::mesh::repair(mesh.mesh);
        }();
        auto repaired = take(std::move(r));
        auto out = std::make_shared<PyMesh>();
        out->mesh = std::move(repaired.mesh);
        out->name = mesh.name;
        const auto& rr = repaired.report;
        py::dict report("vertices_welded"_a = rr.vertices_welded, "max_vertex_shift"_a = rr.max_vertex_shift,
                        "degenerate_triangles_dropped"_a = rr.degenerate_triangles_dropped,
                        "duplicate_triangles_dropped"_a = rr.duplicate_triangles_dropped,
                        "triangles_flipped"_a = rr.triangles_flipped, "components"_a = rr.components,
                        "components_inverted"_a = rr.components_inverted,
                        "orientation_conflicts"_a = rr.orientation_conflicts, "actions"_a = rr.actions);
        return py::make_tuple(out, report);
      },
      "mesh"_a,
      "Welds, drops degenerate and duplicate triangles and orients each component outward. Returns (mesh, "
      "report). The repaired mesh keeps `source` but not the attributes (shatter samples them from the "
      "original).");

  py::class_<cleave::volume::LevelSet, std::shared_ptr<cleave::volume::LevelSet>>(
      m, "LevelSet", "The solid a mesh encloses, as an OpenVDB narrow-band level set signed by winding numbers.")
      .def_property_readonly("voxel_size", &cleave::volume::LevelSet::voxelSize)
      .def_property_readonly("active_voxels", &cleave::volume::LevelSet::activeVoxelCount)
      .def_property_readonly("volume", &cleave::volume::LevelSet::volume, "unit³, of the solid")
      .def(
          "distance",
          [](const cleave::volume::LevelSet& ls, const py::handle& points) {
            const std::vector<Vec3> p = toPoints(points, "points");
            py::array_t<double> out(py::ssize_t(p.size()));
            double* o = out.mutable_data();
            py::gil_scoped_release release;
            for (std::size_t i = 0; i < p.size(); ++i) o[i] = ls.distance(p[i]);
            return out;
          },
          "points"_a, "Signed distances (negative inside) at points (n, 3), clamped to the band.")
      .def(
          "inside",
          [](const cleave::volume::LevelSet& ls, const py::handle& points) {
            const std::vector<Vec3> p = toPoints(points, "points");
            py::array_t<bool> out(py::ssize_t(p.size()));
            bool* o = out.mutable_data();
            py::gil_scoped_release release;
            for (std::size_t i = 0; i < p.size(); ++i) o[i] = ls.inside(p[i]);
            return out;
          },
          "points"_a, "Whether each point (n, 3) lies inside the solid.")
      .def(
          "write",
          [](const cleave::volume::LevelSet& ls, const std::string& path) {
            const Status s = ls.write(path);
            if (!s) raise(s);
          },
          "path"_a, "Writes the grid as an OpenVDB .vdb file.");

  m.def(
      "level_set",
      [](const PyMesh& mesh, double voxel_size, int resolution, int threads, py::object progress) {
        cleave::volume::LevelSetOptions options;
        options.voxel_size = voxel_size;
        options.resolution = resolution;
        options.threads = threads;
        auto bridge = bridgeFor(std::move(progress));
        options.progress = bridge->progress();
        return std::make_shared<cleave::volume::LevelSet>(
            withoutGil(*bridge, [&] { return cleave::volume::LevelSet::fromMesh(mesh.mesh, options); }));
      },
      "mesh"_a, "voxel_size"_a = 0.0, "resolution"_a = 256, "threads"_a = 0, "progress"_a = py::none(),
      "Builds the level set of the mesh's solid: `voxel_size` in mesh units, or `resolution` voxels along the "
      "longest side. Works on open and self-intersecting meshes (winding numbers decide inside). Raises "
      "cleave.Error when the grid would exceed its memory budget, or for a mesh without volume.");

  py::class_<PyFragment, std::shared_ptr<PyFragment>>(m, "Fragment",
                                                      "One piece of a shatter, closed and in the "
                                                      "object's coordinates.")
      .def_property_readonly(
          "vertices",
          [](py::object self) {
            auto& f = self.cast<PyFragment&>().data.fragment.mesh;
            return view(f.vertices, {3}, self);
          },
          "(n, 3) float64 view (no copy).")
      .def_property_readonly(
          "faces",
          [](py::object self) {
            auto& f = self.cast<PyFragment&>().data.fragment.mesh;
            return view(f.triangles, {3}, self);
          },
          "(m, 3) uint32 view (no copy).")
      .def_property_readonly(
          "cap",
          [](py::object self) {
            auto& f = self.cast<PyFragment&>().data.fragment;
            return view<std::uint8_t, bool>(f.cap, {}, self);
          },
          "(m,) bool: True on a fracture face (a cap), False on the object's own surface.")
      .def_property_readonly(
          "cap_uvs",
          [](py::object self) {
            auto& f = self.cast<PyFragment&>().data.fragment;
            return view(f.uv, {3, 2}, self);
          },
          "(m, 3, 2) float32: the caps' planar UVs (0 on the outer surface); they run on across neighbours.")
      .def_property_readonly(
          "uvs",
          [](py::object self) -> py::object {
            auto& f = self.cast<PyFragment&>();
            if (!f.corners || f.corners->uv.empty()) return py::none();
            return optionalView(f.corners->uv[0], {3, 2}, self);
          },
          "(m, 3, 2) float32: the object's first UV set carried onto the outer faces (0 on caps), or None.")
      .def_property_readonly(
          "normals",
          [](py::object self) -> py::object {
            auto& f = self.cast<PyFragment&>();
            return f.corners ? optionalView(f.corners->normal, {3, 3}, self) : py::none();
          },
          "(m, 3, 3) float32: the object's corner normals on the outer faces (zero: none), or None.")
      .def_property_readonly(
          "material_ids",
          [](py::object self) -> py::object {
            auto& f = self.cast<PyFragment&>();
            return f.corners ? optionalView(f.corners->material, {}, self) : py::none();
          },
          "(m,) uint32: index into `materials` on the outer faces, CAP_MATERIAL on caps; None without attributes.")
      .def_property_readonly("materials", [](const PyFragment& f) { return materialList(f.materials); })
      .def_property_readonly(
          "volume", [](const PyFragment& f) { return f.data.volume; }, "unit³, of the mesh")
      .def_property_readonly(
          "level_set_volume", [](const PyFragment& f) { return f.data.level_set_volume; },
          "unit³: the level set's volume inside the cell (the reference)")
      .def_property_readonly(
          "mass", [](const PyFragment& f) { return f.data.mass.mass; }, "kg (the material's density)")
      .def_property_readonly("centroid", [](const PyFragment& f) { return vec3(f.data.mass.centroid); })
      .def_property_readonly(
          "inertia", [](const PyFragment& f) { return mat3(f.data.mass.inertia); },
          "(3, 3) about the centroid, object axes")
      .def_property_readonly(
          "method",
          [](const PyFragment& f) {
            return f.data.method == cleave::volume::FragmentMethod::Bsp ? "bsp" : "level set";
          },
          "\"bsp\": clipped exactly; \"level set\": re-extracted from the level set (see `why`)")
      .def_property_readonly("why", [](const PyFragment& f) { return f.data.why; })
      .def_property_readonly("cell", [](const PyFragment& f) { return f.data.cell; })
      .def_property_readonly("seed", [](const PyFragment& f) { return vec3(f.seed); })
      .def_property_readonly("closed", [](const PyFragment& f) { return f.data.closed; })
      .def_property_readonly("nonmanifold_edges", [](const PyFragment& f) { return f.data.nonmanifold_edges; })
      .def("__repr__", [](const PyFragment& f) {
        return "<cleave.Fragment cell " + std::to_string(f.data.cell) + ": " +
               std::to_string(f.data.fragment.mesh.triangleCount()) + " triangles, volume " +
               std::to_string(f.data.volume) + ">";
      });

  py::class_<PyShatterer, std::shared_ptr<PyShatterer>>(
      m, "Shatterer",
      "An object prepared for shattering once (repaired, holes closed, level set, BSP), then shattered as often "
      "as asked; a second shatter costs a fraction of the first.")
      .def(py::init(&makeShatterer), "mesh"_a, "material"_a = "glass", "shell"_a = 0.0, "resolution"_a = 0,
           "voxel_size"_a = 0.0, "repair"_a = true, "threads"_a = 0, "progress"_a = py::none(),
           "Prepares `mesh`. `material`: a preset name, a dict of Material fields (with an optional "
           "\"preset\") or None for glass. `shell` > 0 turns open parts into shells that thick (mesh units).")
      .def("shatter", &shatterWith, "pieces"_a = 100, "impact"_a = py::none(), "seed"_a = 1, "sigma"_a = 0.25,
           "uniform"_a = false, "seeds"_a = py::none(), "progress"_a = py::none(),
           "Fragments: `pieces` Voronoi seeds, normal around `impact` (a point) with spread `sigma` × the "
           "diagonal, or uniform in the solid; or the given `seeds` (n, 3). Same seed, same fragments.")
      .def_property_readonly(
          "volume", [](const PyShatterer& s) { return s.shatterer->volume(); },
          "unit³: the reference volume the fragments sum to")
      .def_property_readonly(
          "exact", [](const PyShatterer& s) { return s.shatterer->exact(); },
          "True when the object is closed and its fragments are clipped exactly")
      .def_property_readonly("warnings", [](const PyShatterer& s) { return s.shatterer->warnings(); })
      .def_property_readonly("stages", [](const PyShatterer& s) {
        py::list out;
        for (const auto& st : s.shatterer->stages())
          out.append(py::dict("name"_a = st.name, "ran"_a = st.ran, "seconds"_a = st.seconds, "error"_a = st.error,
                              "error_kind"_a = st.error_kind, "summary"_a = st.summary));
        return out;
      });

  m.def(
      "shatter",
      [](const PyMesh& mesh, long long pieces, const py::object& impact, std::uint64_t seed, const py::object& material,
         double shell, double sigma, bool uniform, const py::object& seeds, bool repair, int threads,
         py::object progress) {
        auto s = makeShatterer(mesh, material, shell, 0, 0, repair, threads, progress);
        return shatterWith(*s, pieces, impact, seed, sigma, uniform, seeds, progress);
      },
      "mesh"_a, "pieces"_a = 100, "impact"_a = py::none(), "seed"_a = 1, "material"_a = "glass", "shell"_a = 0.0,
      "sigma"_a = 0.25, "uniform"_a = false, "seeds"_a = py::none(), "repair"_a = true, "threads"_a = 0,
      "progress"_a = py::none(),
      "Shatters `mesh` into closed fragments that sum to its volume (Shatterer(mesh).shatter(...) in one "
      "call). The fragments carry the mesh's UVs and materials on their outer faces; caps are tagged.");

  m.def(
      "_simulate",
      [](const std::vector<std::shared_ptr<PyFragment>>& fragments, const PyMesh& object, const py::object& material,
         const py::object& ground, double friction, double restitution, const py::handle& gravity,
         const py::handle& velocity, const std::vector<py::dict>& impactors, double duration, double frame_rate,
         std::uint64_t seed, bool pd, int threads, py::object progress) {
        cleave::sim::EventOptions o;
        o.material = materialFrom(material);
        if (!ground.is_none()) o.ground = cleave::sim::EventGround{ground.cast<double>(), friction, restitution};
        o.gravity = toVec3(gravity, "gravity");
        o.velocity = toVec3(velocity, "velocity");
        for (const py::dict& d : impactors) {
          cleave::sim::EventImpactor im;
          for (auto item : d) {
            const std::string key = item.first.cast<std::string>();
            if (key == "position")
              im.position = toVec3(item.second, "impactor position");
            else if (key == "velocity")
              im.velocity = toVec3(item.second, "impactor velocity");
            else if (key == "radius")
              im.radius = item.second.cast<double>();
            else if (key == "mass")
              im.mass = item.second.cast<double>();
            else
              raise({ErrorCode::InvalidArgument, "impactor: unknown key \"" + key + "\""});
          }
          o.impactors.push_back(im);
        }
        o.duration = duration;
        o.frame_rate = frame_rate;
        o.seed = seed;
        o.pd = pd;
        o.threads = threads;
        std::vector<cleave::sim::EventFragment> in;
        for (const auto& f : fragments)
          in.push_back(
              {&f->data.fragment.mesh, f->data.volume, f->data.mass.mass, f->data.mass.centroid, f->data.mass.inertia});
        auto bridge = bridgeFor(std::move(progress));
        const cleave::Progress report = bridge->progress();
        auto r = withoutGil(*bridge, [&] { return cleave::sim::simulateEvent(in, object.mesh, o, report); });
        const std::size_t frames = r.frames.size(), n = fragments.size();
        py::array_t<double> positions({py::ssize_t(frames), py::ssize_t(n), py::ssize_t(3)});
        py::array_t<double> rotations({py::ssize_t(frames), py::ssize_t(n), py::ssize_t(4)});
        fillPoses(r.frames, n, positions, rotations);
        py::list phases;
        for (const auto& ph : r.phases)
          phases.append(py::dict("name"_a = ph.name, "ran"_a = ph.ran, "start"_a = ph.start, "end"_a = ph.end,
                                 "seconds"_a = ph.seconds, "steps"_a = ph.steps, "error"_a = ph.error,
                                 "error_kind"_a = ph.error_kind, "summary"_a = ph.summary));
        py::list switches;
        for (const auto& sw : r.switches)
          switches.append(py::dict("name"_a = sw.name, "time"_a = sw.time, "momentum_error"_a = sw.momentum_error,
                                   "energy_error"_a = sw.energy_error));
        py::dict out;
        out["positions"] = positions;
        out["rotations"] = rotations;
        out["cluster"] = r.piece;
        out["pieces"] = r.clusters;
        out["frame_rate"] = frame_rate;
        out["fragments"] = fragments;
        out["files"] = py::list();
        out["warnings"] = r.notes;
        out["report"] =
            py::dict("phases"_a = phases, "switches"_a = switches, "contact_time"_a = r.contact_time,
                     "contact_speed"_a = r.contact_speed, "broken_bonds"_a = r.broken_bonds, "bonds"_a = r.bonds,
                     "at_rest"_a = r.at_rest, "rest_time"_a = r.rest_time, "pd_energy_error"_a = r.pd_energy_error);
        return out;
      },
      "fragments"_a, "object"_a, "material"_a, "ground"_a, "friction"_a, "restitution"_a, "gravity"_a, "velocity"_a,
      "impactors"_a, "duration"_a, "frame_rate"_a, "seed"_a, "pd"_a, "threads"_a, "progress"_a);

  m.def(
      "_run",
      [](const std::string& text, const std::string& name, bool is_path, const std::string& out_dir, int threads,
         py::object progress) {
        auto bridge = bridgeFor(std::move(progress));
        cleave::SceneRunOptions options;
        options.out_dir = out_dir;
        options.threads = threads;
        options.progress = bridge->progress();
        double frame_rate = 0;
        auto result = withoutGil(*bridge, [&]() -> cleave::Result<cleave::SceneResult> {
          auto scene = is_path ? cleave::loadScene(text) : cleave::parseScene(text, name);
          if (!scene) return scene.status();
          frame_rate = scene->frame_rate;
          return cleave::runScene(*scene, options);
        });
        // Poses per frame: positions (F, N, 3) in m, rotations (F, N, 4) as w, x, y, z since time 0.
        py::dict out;
        const std::size_t n = result.fragments.size();
        std::size_t frames = result.event ? result.event->frames.size() : 0;
        py::array_t<double> positions({py::ssize_t(frames), py::ssize_t(n), py::ssize_t(3)});
        py::array_t<double> rotations({py::ssize_t(frames), py::ssize_t(n), py::ssize_t(4)});
        if (result.event) fillPoses(result.event->frames, n, positions, rotations);
        out["frame_rate"] = frame_rate;
        out["positions"] = positions;
        out["rotations"] = rotations;
        py::list files;
        for (const auto& f : result.files) files.append(f.string());
        out["files"] = files;
        out["warnings"] = result.warnings;
        out["report_json"] = result.report_json;
        out["pieces"] = result.event ? result.event->clusters : std::size_t(result.fragments.size());
        py::list clusters;
        for (const auto& f : result.fragments) clusters.append(f.piece);
        out["cluster"] = clusters;
        out["fragments"] = fragmentsOf(std::move(result.shatter), nullptr);
        return out;
      },
      "text"_a, "name"_a, "is_path"_a, "out_dir"_a, "threads"_a, "progress"_a);
}
