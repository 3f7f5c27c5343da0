"""How the default ligament attachment sites in ``data/attachments.yaml`` were placed.

Run ``python -m geometry.place_default_ligaments`` to recompute them on the installed myo-sim
meshes and print the result (``--write`` updates the ligament points in data/attachments.yaml,
keeping every parameter and all muscles).

Method. Landmarks are found programmatically on the bone meshes, expressed in G (x medial,
y anterior, z inferior) after subdividing them to <= 1 mm edges (subdivision points lie exactly on
the original triangles): extremes of the bone in a direction within a region (e.g. the lateral
malleolus = the distal 15 mm of the fibula). Each attachment is the surface point nearest to a
target built from those landmarks, following the descriptions of the ligament footprints in
Golano et al. 2010, "Anatomy of the ankle ligaments: a pictorial essay", Knee Surg Sports
Traumatol Arthrosc 18:557-569 (lateral collateral, deltoid and talocalcaneal ligaments) and the
thesis's Fig 5.5 description (ligaments adapted from Primal Pictures anatomy.tv). Every point is
snapped to its bone surface (trimesh.proximity.closest_point) and stored in its bone frame. The
placement is OUR reconstruction on these coarse (gait2392-era) meshes, not measured data.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
import trimesh

from geometry.anatomy import Anatomy, load_default_anatomy

GOLANO = "Golano et al. 2010 (Knee Surg Sports Traumatol Arthrosc 18:557-569)"


@dataclass(frozen=True)
class Placement:
    name: str
    description: str
    origin_bone: str
    origin_G: np.ndarray
    insertion_bone: str
    insertion_G: np.ndarray
    how: str


class _Bone:
    """A bone's surface in G, densified for landmark search."""

    def __init__(self, anatomy: Anatomy, name: str):
        self.name = name
        self.mesh_G = anatomy.mesh_G(name)
        v, f = trimesh.remesh.subdivide_to_size(self.mesh_G.vertices, self.mesh_G.faces, max_edge=0.001)
        self.v = np.asarray(v)
        self.lo, self.hi = self.v.min(0), self.v.max(0)
        self.centre = self.v.mean(0)

    def frac(self, axis: int, t: float) -> float:
        return self.lo[axis] + t * (self.hi[axis] - self.lo[axis])

    def extreme(self, direction, mask=None) -> np.ndarray:
        d = np.asarray(direction, float)
        v = self.v if mask is None else self.v[mask(self.v)]
        if len(v) == 0:
            raise RuntimeError(f"{self.name}: empty landmark region")
        return v[np.argmax(v @ d)]

    def nearest(self, target, mask=None) -> np.ndarray:
        v = self.v if mask is None else self.v[mask(self.v)]
        if len(v) == 0:
            raise RuntimeError(f"{self.name}: empty landmark region")
        return v[np.argmin(np.linalg.norm(v - np.asarray(target, float), axis=1))]


X, Y, Z = np.eye(3)  # medial, anterior, inferior (G)


def place(anatomy: Anatomy | None = None) -> list[Placement]:
    a = anatomy or load_default_anatomy("right")
    fib, tib, tal, foot = (_Bone(a, n) for n in ("fibula", "tibia", "talus", "foot"))

    # Lateral malleolus: distal 15 mm of the fibula; its tip is the most distal point.
    tip = fib.extreme(Z)
    lm = lambda lo, hi: (lambda v: (v[:, 2] >= tip[2] - hi) & (v[:, 2] <= tip[2] - lo))
    lm_ant_mid = fib.extreme(Y, lm(0.006, 0.014))        # anterior border ~10 mm above the tip
    lm_ant_low = fib.extreme(Y + 0.5 * Z, lm(0.0, 0.006))  # anterior part of the tip
    lm_fossa = fib.extreme(X - Y, lm(0.004, 0.015))       # malleolar (digital) fossa: posteromedial

    # Medial malleolus: distal 15 mm of the tibia, medial third.
    tib_low = tib.extreme(Z)
    mm = lambda v: (v[:, 2] >= tib_low[2] - 0.015) & (v[:, 0] >= tib.frac(0, 0.6))
    mm_tip = tib.extreme(Z + 0.3 * X, mm)
    mm_ant = tib.extreme(Y + 0.3 * Z, mm)                 # anterior colliculus
    mm_post = tib.extreme(-Y + 0.3 * Z, mm)               # posterior colliculus

    # Talus: regions by the fraction of its antero-posterior length (y).
    ty = lambda t0, t1: (lambda v: (v[:, 1] >= tal.frac(1, t0)) & (v[:, 1] <= tal.frac(1, t1)))
    # ATaFL runs anteromedially, nearly horizontal at neutral: nearest lateral-half talus surface to a
    # target 18 mm anteromedial of its fibular origin (talar body/neck anterior to the lateral facet).
    lat_half = lambda v: v[:, 0] <= tal.centre[0]
    tal_lat_body = tal.nearest(lm_ant_mid + 0.018 * np.array([0.5, 0.85, 0.1]) / np.linalg.norm([0.5, 0.85, 0.1]), lat_half)
    tal_post_lat = tal.extreme(-Y + 0.2 * Z)   # posterior process (lateral tubercle), PTaFL runs posteromedially
    tal_post_med = tal.extreme(-Y + 0.5 * X, lambda v: v[:, 0] >= tal.centre[0])   # posteromedial tubercle
    tal_lat_proc = tal.extreme(-X + Z, ty(0.2, 0.6))                                # lateral process
    tal_neck_inf = tal.extreme(Z - 0.5 * X, ty(0.55, 0.8))                          # inferior neck, lateral
    tal_neck_dors = tal.extreme(-Z + 0.3 * X, ty(0.65, 0.85))                       # dorsal neck
    tal_neck_med = tal.extreme(X, ty(0.55, 0.8))                                    # medial neck
    tal_sulcus = tal.nearest(tal.centre + np.array([-0.004, 0.0, 0.03]), ty(0.4, 0.65))  # sulcus tali

    # Foot bone (calcaneus .. metatarsals).
    heel = lambda v: (v[:, 1] >= foot.lo[1]) & (v[:, 1] <= tal.frac(1, 0.5))
    lateral = lambda v: v[:, 0] <= foot.centre[0] - 0.008
    # CFL runs posteroinferiorly from the tip: nearest lateral calcaneal wall point that is >= 8 mm
    # posterior and >= 12 mm inferior to the tip.
    cfl_ins = foot.nearest(tip, lambda v: heel(v) & lateral(v) & (v[:, 1] <= tip[1] - 0.008) & (v[:, 2] >= tip[2] + 0.012))
    ltacl_ins = foot.nearest(tal_lat_proc + np.array([0.0, 0.004, 0.010]), lambda v: lateral(v))
    atcl_ins = foot.nearest(tal_neck_inf + np.array([0.0, 0.004, 0.006]))
    itcl_ins = foot.nearest(tal_sulcus + np.array([0.0, 0.0, 0.004]))
    nav = lambda v: (v[:, 1] >= tal.hi[1] - 0.004) & (v[:, 1] <= tal.hi[1] + 0.02)
    nav_dors = foot.extreme(-Z + 0.3 * X, lambda v: nav(v) & (v[:, 0] >= tal.centre[0] - 0.005))
    nav_tub = foot.extreme(X - 0.2 * Z, nav)                                      # navicular tuberosity
    sust = foot.extreme(X, lambda v: (v[:, 1] >= tal.frac(1, 0.2)) & (v[:, 1] <= tal.frac(1, 0.6))
                        & (v[:, 2] >= tal.hi[2] - 0.004))                          # sustentaculum tali

    P = Placement
    return [
        P("ATaFL", "anterior talofibular ligament", "fibula", lm_ant_mid, "talus", tal_lat_body,
          f"origin: anterior border of the lateral malleolus ~10 mm proximal to its tip; insertion: talar body "
          f"just anterior to the lateral malleolar facet, nearest lateral talus point to a target 18 mm anteromedial "
          f"of the origin ({GOLANO})"),
        P("PTaFL", "posterior talofibular ligament", "fibula", lm_fossa, "talus", tal_post_lat,
          f"origin: malleolar (digital) fossa on the posteromedial lateral malleolus; insertion: posterior talar "
          f"process / lateral tubercle (most posterior talus point) ({GOLANO})"),
        P("CFL", "calcaneofibular ligament", "fibula", lm_ant_low, "foot", cfl_ins,
          f"origin: anterior part of the lateral malleolar tip, below the ATaFL; insertion: lateral calcaneal wall "
          f"posterosuperior to the peroneal trochlea: nearest lateral-wall point >= 8 mm posterior and >= 12 mm inferior "
          f"to the tip ({GOLANO})"),
        P("LTaCL", "lateral talocalcaneal ligament", "talus", tal_lat_proc, "foot", ltacl_ins,
          f"origin: lateral process of the talus; insertion: lateral calcaneal surface anteroinferior to it, "
          f"deep and parallel to the CFL ({GOLANO})"),
        P("ATCL", "anterior talocalcaneal ligament", "talus", tal_neck_inf, "foot", atcl_ins,
          f"origin: inferolateral talar neck; insertion: dorsal calcaneus at the anterior sinus tarsi, nearest "
          f"calcaneal surface ({GOLANO})"),
        P("ITCL", "interosseous talocalcaneal ligament", "talus", tal_sulcus, "foot", itcl_ins,
          f"origin: sulcus tali between the posterior and middle facets; insertion: opposite sulcus calcanei "
          f"(nearest calcaneal surface) ({GOLANO})"),
        P("TaNL", "dorsal talonavicular ligament", "talus", tal_neck_dors, "foot", nav_dors,
          f"origin: dorsal talar neck; insertion: dorsal navicular (navicular is part of the foot mesh) ({GOLANO})"),
        P("TiNL", "tibionavicular ligament (deltoid, superficial)", "tibia", mm_ant, "foot", nav_tub,
          f"origin: anterior colliculus of the medial malleolus; insertion: navicular tuberosity, the most "
          f"medial point of the midfoot just anterior to the talar head ({GOLANO})"),
        P("TiCL", "tibiocalcaneal ligament (deltoid, superficial)", "tibia", mm_tip, "foot", sust,
          f"origin: tip of the medial malleolus; insertion: sustentaculum tali (most medial calcaneus below the "
          f"talus) ({GOLANO})"),
        P("ATiTL", "anterior tibiotalar ligament (deltoid, deep)", "tibia", mm_ant, "talus", tal_neck_med,
          f"origin: anterior colliculus of the medial malleolus; insertion: medial talar neck ({GOLANO})"),
        P("PTiTL", "posterior tibiotalar ligament (deltoid, deep)", "tibia", mm_post, "talus", tal_post_med,
          f"origin: posterior colliculus / intercollicular groove of the medial malleolus; insertion: "
          f"posteromedial talar tubercle ({GOLANO})"),
    ]


def to_bone_points(anatomy: Anatomy, placement: Placement, decimals: int = 6):
    """Snap both ends to their bone surfaces and return bone-frame coordinates (rounded to 1 um)."""
    out = []
    for bone, pG in ((placement.origin_bone, placement.origin_G), (placement.insertion_bone, placement.insertion_G)):
        p_bone = anatomy.to_bone(bone, pG)
        cp, _ = anatomy.bones[bone].closest_point(p_bone)
        out.append((bone, np.round(cp, decimals)))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="update the ligament points of data/attachments.yaml")
    args = ap.parse_args(argv)
    a = load_default_anatomy("right")
    placements = place(a)
    rows = []
    for pl in placements:
        pts = to_bone_points(a, pl)
        L = np.linalg.norm(a.to_G(*pts[0]) - a.to_G(*pts[1]))
        rows.append((pl, pts))
        print(f"{pl.name:6s} L = {L * 1e3:5.1f} mm  {pts[0][0]}:{pts[0][1].tolist()} -> {pts[1][0]}:{pts[1][1].tolist()}")
    if args.write:
        from geometry.attachments import PathPoint, load_attachments

        s = load_attachments()
        for pl, pts in rows:
            e = s.element(pl.name)
            new = (PathPoint(pts[0][0], pts[0][1], None, "origin"), PathPoint(pts[1][0], pts[1][1], None, "insertion"))
            from dataclasses import replace

            s = s._replace_element(pl.name, replace(e, points=new, source="placed by geometry/place_default_ligaments.py: " + pl.how))
        print("wrote", s.save())


if __name__ == "__main__":
    main()
