"""Tests of the Python module cleave (src/python), run by ctest with the build tree's package first on
sys.path. References are independent of the code under test: the unit cube's analytic volume, the
mesh's own divergence volume from cleave.info, numpy's arithmetic on the returned arrays."""

import math
import os
import tempfile
import threading
import unittest

import numpy as np

import cleave

CGAL = os.environ.get("CLEAVE_CGAL_MESHES", "")
ASSIMP = os.environ.get("CLEAVE_ASSIMP_MODELS", "/usr/share/assimp/models")
BUNNY = os.path.join(CGAL, "bunny00.off")
DUCK = os.path.join(ASSIMP, "Collada", "duck.dae")


def unit_cube(offset=(0.0, 0.0, 0.0)):
    v = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float) + offset
    f = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    return cleave.Mesh(v, f, name="unit cube")


def divergence_volume(vertices, faces):
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


class MeshTest(unittest.TestCase):
    def test_load_gives_numpy_views_of_the_mesh(self):
        m = cleave.load(BUNNY)
        self.assertEqual(m.vertices.shape, (len(m.vertices), 3))
        self.assertEqual(m.vertices.dtype, np.float64)
        self.assertEqual(m.faces.shape, (len(m), 3))
        self.assertEqual(m.faces.dtype, np.uint32)
        self.assertEqual(m.report["reader"], "cleave-off")
        self.assertLess(int(m.faces.max()), len(m.vertices))
        # A view, not a copy: what is written through one read shows in the next.
        v = m.vertices
        self.assertFalse(v.flags["OWNDATA"])
        old = float(v[0, 0])
        v[0, 0] = old + 1.0
        self.assertEqual(float(m.vertices[0, 0]), old + 1.0)
        del m  # the arrays keep the mesh alive
        self.assertEqual(float(v[0, 0]), old + 1.0)

    def test_a_mesh_from_arrays_has_the_analytic_volume(self):
        cube = unit_cube(offset=(2.0, -1.0, 0.5))
        info = cleave.info(cube)
        self.assertTrue(info["closed"])
        self.assertAlmostEqual(info["volume"], 1.0, places=12)
        np.testing.assert_allclose(info["centroid"], [2.5, -0.5, 1.0], atol=1e-12)
        # A unit cube of density 1000 about its centroid: I = m (a² + a²) / 12 on the diagonal.
        np.testing.assert_allclose(np.diag(info["inertia"]), [1000.0 / 6.0] * 3, rtol=1e-12)

    def test_bad_arrays_raise_cleave_error_with_one_line(self):
        v = np.zeros((3, 3))
        with self.assertRaises(cleave.Error) as e:
            cleave.Mesh(v, [[0, 1, 7]], name="bad.obj")
        self.assertEqual(e.exception.code, "invalid_argument")
        self.assertIn("bad.obj", str(e.exception))
        self.assertNotIn("\n", str(e.exception))
        v[1, 1] = math.nan
        with self.assertRaises(cleave.Error) as e:
            cleave.Mesh(v, [[0, 1, 2]])
        self.assertEqual(e.exception.code, "non_finite_input")
        with self.assertRaises(ValueError):
            cleave.Mesh(np.zeros((3, 2)), [[0, 1, 2]])

    def test_load_errors_name_the_file(self):
        with self.assertRaises(cleave.Error) as e:
            cleave.load("/nonexistent/chair.obj")
        self.assertEqual(e.exception.code, "not_found")
        self.assertIn("/nonexistent/chair.obj", str(e.exception))
        with tempfile.NamedTemporaryFile(suffix=".off", mode="w") as bad:
            bad.write("OFF\n3 1 0\n0 0 0\n1 0 0\n")
            bad.flush()
            with self.assertRaises(cleave.Error) as e:
                cleave.load(bad.name)
            self.assertIn(bad.name, str(e.exception))

    def test_repair_welds_a_soup(self):
        cube = unit_cube()
        soup_v = cube.vertices[cube.faces.reshape(-1)]
        soup = cleave.Mesh(soup_v, np.arange(len(soup_v)).reshape(-1, 3))
        self.assertFalse(cleave.info(soup)["closed"])
        repaired, report = cleave.repair(soup)
        self.assertEqual(len(repaired.vertices), 8)
        self.assertGreater(report["vertices_welded"], 0)
        self.assertTrue(cleave.info(repaired)["closed"])

    def test_level_set_knows_inside_from_outside(self):
        cube = unit_cube()
        ls = cleave.level_set(cube, resolution=64)
        self.assertAlmostEqual(ls.volume, 1.0, delta=4 * ls.voxel_size)
        np.testing.assert_array_equal(ls.inside([[0.5, 0.5, 0.5], [3.0, 3.0, 3.0]]), [True, False])
        d = ls.distance([[0.5, 0.5, 0.25]])
        self.assertLess(d[0], 0.0)


class ShatterTest(unittest.TestCase):
    def test_cube_fragments_sum_to_its_volume_and_are_closed(self):
        pieces = cleave.shatter(unit_cube(), pieces=20, seed=4)
        self.assertGreaterEqual(len(pieces), 20)
        self.assertAlmostEqual(sum(p.volume for p in pieces), 1.0, delta=1e-12)
        for p in pieces:
            self.assertTrue(p.closed)
            self.assertEqual(p.nonmanifold_edges, 0)
            self.assertEqual(p.method, "bsp")
            # The reported volume is the fragment mesh's own.
            self.assertAlmostEqual(divergence_volume(p.vertices, p.faces), p.volume, delta=1e-13)
            self.assertAlmostEqual(p.mass, 2500.0 * p.volume, delta=1e-9)  # glass
            self.assertEqual(p.cap.dtype, np.bool_)
            self.assertTrue(p.cap.any())
            self.assertEqual(p.cap_uvs.shape, (len(p.faces), 3, 2))

    def test_the_same_seed_gives_the_same_fragments_whatever_the_threads(self):
        bunny = cleave.load(BUNNY)
        a = cleave.shatter(bunny, pieces=30, seed=9, threads=1)
        b = cleave.shatter(bunny, pieces=30, seed=9, threads=2)
        c = cleave.shatter(bunny, pieces=30, seed=10)
        self.assertEqual(len(a), len(b))
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x.vertices, y.vertices)
            np.testing.assert_array_equal(x.faces, y.faces)
        self.assertFalse(len(a) == len(c) and all(np.array_equal(x.vertices, y.vertices) for x, y in zip(a, c)))

    def test_bunny_fragments_match_the_mesh_volume_and_the_shatterer_reuses_its_work(self):
        bunny = cleave.load(BUNNY)
        reference = cleave.info(bunny, self_intersections=False)["volume"]
        s = cleave.Shatterer(bunny, material="glass")
        self.assertTrue(s.exact)
        for seed in (1, 2):
            pieces = s.shatter(pieces=50, impact=bunny.vertices[100], seed=seed)
            total = sum(p.volume for p in pieces)
            self.assertLess(abs(total - reference) / reference, 1e-9)
            centroid = sum(p.mass * p.centroid for p in pieces) / sum(p.mass for p in pieces)
            self.assertTrue(np.all(np.isfinite(centroid)))
        names = [st["name"] for st in s.stages]
        self.assertIn("levelset", names)

    def test_given_seeds_make_one_fragment_each(self):
        seeds = [[0.25, 0.5, 0.5], [0.75, 0.5, 0.5]]
        pieces = cleave.shatter(unit_cube(), seeds=seeds)
        self.assertEqual(len(pieces), 2)
        self.assertAlmostEqual(pieces[0].volume, 0.5, delta=1e-12)
        self.assertAlmostEqual(pieces[1].volume, 0.5, delta=1e-12)

    def test_materials_and_uvs_survive_on_the_outer_faces(self):
        duck = cleave.load(DUCK)
        self.assertIsNotNone(duck.uvs)
        textured = [i for i, m in enumerate(duck.materials) if m["base_colour_texture"]]
        self.assertTrue(textured, "the Collada duck has an image texture")
        lo, hi = duck.uvs.reshape(-1, 2).min(axis=0), duck.uvs.reshape(-1, 2).max(axis=0)
        pieces = cleave.shatter(duck, pieces=10, seed=2)
        outer = 0
        for p in pieces:
            self.assertEqual(p.uvs.shape, (len(p.faces), 3, 2))
            ids = p.material_ids
            self.assertTrue(np.all(ids[p.cap] == cleave.CAP_MATERIAL))
            on_outer = ~p.cap
            outer += int(on_outer.sum())
            self.assertTrue(np.all(np.isin(ids[on_outer], textured)))
            uv = p.uvs[on_outer].reshape(-1, 2)
            self.assertTrue(np.all(uv >= lo - 1e-4) and np.all(uv <= hi + 1e-4))
            self.assertEqual(p.materials[textured[0]]["base_colour_texture"],
                             duck.materials[textured[0]]["base_colour_texture"])
        self.assertGreater(outer, 0)


class ProgressTest(unittest.TestCase):
    def test_progress_reports_stages_and_false_cancels(self):
        seen = []
        cleave.shatter(unit_cube(), pieces=10, progress=lambda stage, f: seen.append((stage, f)))
        self.assertGreater(len(seen), 5)
        self.assertTrue(all(0.0 <= f <= 1.0 for _, f in seen))
        with self.assertRaises(cleave.Cancelled) as e:
            cleave.level_set(cleave.load(BUNNY), progress=lambda stage, f: f < 0.3)
        self.assertEqual(e.exception.code, "cancelled")
        self.assertIsInstance(e.exception, cleave.Error)

    def test_an_exception_in_the_callable_reaches_the_caller(self):
        def boom(stage, fraction):
            raise ValueError("stop here")

        with self.assertRaises(ValueError) as e:
            cleave.shatter(unit_cube(), pieces=5, progress=boom)
        self.assertIn("stop here", str(e.exception))

    def test_long_calls_release_the_gil(self):
        # Another Python thread counts while the shatter runs. Between the shatter's first and last
        # progress reports it can only count if the call let go of the GIL.
        counter = [0]
        stop = threading.Event()

        def count():
            while not stop.is_set():
                counter[0] += 1

        marks = []
        worker = threading.Thread(target=count)
        worker.start()
        try:
            cleave.shatter(cleave.load(BUNNY), pieces=40, threads=1, progress=lambda s, f: marks.append(counter[0]))
        finally:
            stop.set()
            worker.join()
        self.assertGreater(len(marks), 2)
        self.assertGreater(marks[-1] - marks[0], 1000)


class RunTest(unittest.TestCase):
    SCENE = {
        "object": {"primitive": "box", "dimensions": [0.3, 0.3, 0.3], "rotation": [20, 10, 0]},
        "material": {"preset": "glass"},
        "ground": {"height": 0},
        "drop_height": 1,
        "seeding": {"count": 8, "seed": 1},
        "duration": 1.0,
        "frame_rate": 30,
        "outputs": {"fragments": False, "gltf": False, "frames": False},
    }

    def test_a_scene_dict_runs_and_gives_poses_per_frame(self):
        r = cleave.run(self.SCENE, threads=1)
        frames, n = r.positions.shape[:2]
        self.assertEqual(n, len(r.fragments))
        self.assertEqual(frames, round(1.0 * 30) + 1)
        self.assertEqual(r.rotations.shape, (frames, n, 4))
        self.assertTrue(np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.rotations)))
        np.testing.assert_allclose(np.linalg.norm(r.rotations, axis=2), 1.0, atol=1e-9)
        # At time 0 each fragment sits at its own centroid, unturned.
        np.testing.assert_allclose(r.positions[0], [f.centroid for f in r.fragments], atol=1e-12)
        # It fell: every centroid ends lower than it started, and on or above the ground.
        self.assertTrue(np.all(r.positions[-1, :, 2] < r.positions[0, :, 2]))
        self.assertTrue(np.all(r.positions[-1, :, 2] > 0))
        self.assertIn("stages", r.report)
        self.assertEqual(r.files, [])
        again = cleave.run(self.SCENE, threads=2)
        np.testing.assert_array_equal(again.positions, r.positions)

    def test_a_bad_scene_names_its_json_path(self):
        bad = dict(self.SCENE, duration=-1)
        with self.assertRaises(cleave.Error) as e:
            cleave.run(bad)
        self.assertIn("duration", str(e.exception))
        with self.assertRaises(cleave.Error):
            cleave.run("/nonexistent/scene.json")
        with self.assertRaises(TypeError):
            cleave.run(42)

    def test_out_dir_gets_the_scenes_files(self):
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "drop")
            scene = dict(self.SCENE, outputs={"fragments": "obj", "gltf": True, "frames": False})
            r = cleave.run(scene, out_dir=out)
            self.assertTrue(os.path.isfile(os.path.join(out, "event.glb")))
            self.assertTrue(os.path.isfile(os.path.join(out, "report.json")))
            self.assertTrue(all(os.path.isfile(f) for f in r.files))


class SimulateTest(unittest.TestCase):
    def test_fragments_dropped_on_the_ground_fall_and_come_to_rest_above_it(self):
        cube = unit_cube(offset=(-0.5, -0.5, 2.0))  # 1 m glass cube, its base 2 m up
        pieces = cleave.shatter(cube, pieces=6, seed=3)
        r = cleave.simulate(pieces, cube, ground=0.0, duration=2.0, frame_rate=30, threads=1)
        frames, n = r.positions.shape[:2]
        self.assertEqual(n, len(pieces))
        self.assertEqual(frames, 61)
        np.testing.assert_allclose(r.positions[0], [p.centroid for p in pieces], atol=1e-12)
        # Free fall until the first contact: z(t) = z0 - g t^2 / 2, the closed form, at frame 10.
        t = 10 / 30.0
        self.assertGreater(r.report["contact_time"], t)
        np.testing.assert_allclose(r.positions[10, :, 2], r.positions[0, :, 2] - 0.5 * 9.81 * t * t, atol=1e-9)
        self.assertTrue(np.all(r.positions[-1, :, 2] > 0.0))
        self.assertTrue(np.all(r.positions[-1, :, 2] < 1.0))
        np.testing.assert_allclose(np.linalg.norm(r.rotations, axis=2), 1.0, atol=1e-9)
        names = [ph["name"] for ph in r.report["phases"]]
        self.assertEqual(names, ["flight", "peridynamics", "rigid"])
        for sw in r.report["switches"]:
            self.assertLess(sw["momentum_error"], 1e-6)
        again = cleave.simulate(pieces, cube, ground=0.0, duration=2.0, frame_rate=30, threads=2)
        np.testing.assert_array_equal(again.positions, r.positions)

    def test_bad_event_settings_raise(self):
        cube = unit_cube()
        pieces = cleave.shatter(cube, pieces=3)
        with self.assertRaises(cleave.Error):
            cleave.simulate(pieces, cube, duration=-1)
        with self.assertRaises(cleave.Error):
            cleave.simulate(pieces, cube, impactors=[{"colour": 1}])


class AttributeArraysTest(unittest.TestCase):
    def test_uvs_and_material_ids_given_as_arrays_reach_the_outer_faces(self):
        cube = unit_cube()
        faces = cube.faces
        uvs = (cube.vertices[faces][:, :, :2] * 0.5).astype(np.float32)  # u = x / 2, v = y / 2
        ids = np.arange(len(faces)) % 2
        m = cleave.Mesh(cube.vertices, faces, uvs=uvs, material_ids=ids, materials=["wood", "paint"])
        self.assertEqual([x["name"] for x in m.materials], ["wood", "paint"])
        pieces = cleave.shatter(m, pieces=8, seed=5)
        for p in pieces:
            outer = ~p.cap
            self.assertTrue(np.all(np.isin(p.material_ids[outer], [0, 1])))
            self.assertTrue(np.all(p.material_ids[p.cap] == cleave.CAP_MATERIAL))
            # The planar map is linear, so interpolating it gives u = x / 2, v = y / 2 at every corner.
            corners = p.vertices[p.faces][outer]
            np.testing.assert_allclose(p.uvs[outer], corners[:, :, :2] * 0.5, atol=1e-5)
        with self.assertRaises(cleave.Error):
            cleave.Mesh(cube.vertices, faces, uvs=uvs[:3])
        with self.assertRaises(cleave.Error):
            cleave.Mesh(cube.vertices, faces, material_ids=ids, materials=["only one"])


if __name__ == "__main__":
    unittest.main()
