"""cleave: brittle fracture of real triangle meshes.

Voronoi pre-fracture clipped exactly against the mesh and validated by an OpenVDB level set, and a
peridynamic drop that decides which pieces separate and how they move. Lengths are the mesh's own units
(metres in a scene), masses kilograms, times seconds.

    import cleave
    bunny = cleave.load("bunny00.off")
    pieces = cleave.shatter(bunny, pieces=100, impact=bunny.vertices[0], seed=7)
    sum(p.volume for p in pieces)          # the bunny's volume
    pieces[0].vertices, pieces[0].faces    # numpy views, no copy

Every failure raises cleave.Error with cleave's one-line message (cleave.Cancelled when a progress
callable returned False). Long calls release the GIL and take `progress(stage, fraction)`.
"""

import json as _json
import os as _os

from ._cleave import (  # noqa: F401  (the package's interface)
    CAP_MATERIAL,
    NO_MATERIAL,
    Cancelled,
    Error,
    Fragment,
    LevelSet,
    Mesh,
    Shatterer,
    info,
    level_set,
    load,
    materials,
    repair,
    shatter,
)
from . import _cleave

__version__ = "@PROJECT_VERSION@"

__all__ = [
    "CAP_MATERIAL", "NO_MATERIAL", "Cancelled", "Error", "Fragment", "LevelSet", "Mesh", "RunResult",
    "Shatterer", "info", "level_set", "load", "materials", "repair", "run", "shatter", "simulate",
]


class RunResult:
    """What cleave.run and cleave.simulate give back.

    positions: (frames, fragments, 3) centroid positions in m, frame k at time k / frame_rate.
    rotations: (frames, fragments, 4) rotations since time 0, as quaternions (w, x, y, z).
    fragments: the cleave.Fragment meshes at time 0 (world coordinates, m); fragment f at frame k is
        rotations[k, f] applied to (v - fragments[f].centroid), plus positions[k, f].
    cluster: per fragment, the cluster it ended in (the smallest fragment id in it); pieces: how many.
    report: the run's report (stages with wall time and error, energies, phases) as a dict; for
        simulate, the phases with their errors and the momentum and energy balance at each switch.
    files: what was written (nothing without out_dir); warnings: one line each.
    """

    def __init__(self, raw):
        self.positions = raw["positions"]
        self.rotations = raw["rotations"]
        self.fragments = raw["fragments"]
        self.cluster = raw["cluster"]
        self.pieces = raw["pieces"]
        self.frame_rate = raw["frame_rate"]
        self.files = raw["files"]
        self.warnings = raw["warnings"]
        if "report" in raw:
            self.report = raw["report"]
        else:
            self.report = _json.loads(raw["report_json"]) if raw["report_json"] else {}

    def __repr__(self):
        return "<cleave.RunResult %d fragments, %d frames, %d pieces at the end>" % (
            len(self.fragments), self.positions.shape[0], self.pieces)


def run(scene, out_dir=None, threads=0, progress=None):
    """Runs a scene: a dict in the scene file's JSON form, or the path of a scene file.

    A dict's relative mesh paths are taken from the current folder ("cgal:NAME" and "assimp:PATH" name
    the Debian corpora). With out_dir, the scene's files (fragments, event.glb, frames, report.json) are
    written there as the cleave command writes them, atomically. threads: worker threads (0: all); the
    result does not depend on it. progress(stage, fraction) -> False cancels (cleave.Cancelled).
    Raises cleave.Error naming the scene and the JSON path of a bad value.
    """
    if isinstance(scene, dict):
        text, name, is_path = _json.dumps(scene), _os.path.join(_os.getcwd(), "<scene>"), False
    elif isinstance(scene, (str, _os.PathLike)):
        text, name, is_path = _os.fspath(scene), _os.fspath(scene), True
    else:
        raise TypeError("scene must be a dict or a path, not %s" % type(scene).__name__)
    raw = _cleave._run(text, name, is_path, "" if out_dir is None else _os.fspath(out_dir), int(threads), progress)
    return RunResult(raw)


def simulate(fragments, object, material="glass", ground=0.0, friction=0.5, restitution=0.2,
             gravity=(0.0, 0.0, -9.81), velocity=(0.0, 0.0, 0.0), impactors=(), duration=3.0, frame_rate=60.0,
             seed=1, pd=True, threads=0, progress=None):
    """Drops shattered fragments: flight, peridynamics while bonds between fragments break, then rigid
    bodies until everything rests or `duration` (s) is up. SI units: the fragments and `object` (the
    mesh they were shattered from) in metres, with the masses the shatter gave them (use the same
    `material`, a preset name or dict). ground: the height of the plane z = ground (None: no ground).
    impactors: dicts with position, velocity (m, m/s at time 0), radius (m) and mass (kg). Returns a
    RunResult with a pose per frame for every fragment, in the order given.
    """
    raw = _cleave._simulate(list(fragments), object, material, ground, float(friction), float(restitution),
                            gravity, velocity, [dict(i) for i in impactors], float(duration), float(frame_rate),
                            int(seed), bool(pd), int(threads), progress)
    return RunResult(raw)
