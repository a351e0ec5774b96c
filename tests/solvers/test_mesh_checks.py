"""The shared triangle-mesh validator (solvers/mesh_checks.py): every error and warning it reports, one mesh
each, with the sentence the operators pass on, at extreme scales; a clean mesh passes silently."""

import numpy as np
import pytest

from mesh_factory import grid_disk, icosphere
from solvers.mesh_checks import MeshError, validate_triangle_mesh


def _report(v, f, **kw):
    return validate_triangle_mesh(v, f, raise_on_error=False, **kw)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_clean_meshes_pass_at_every_scale(scale):
    for v, f in (grid_disk(4, 1.0), icosphere(2)):
        r = validate_triangle_mesh(scale * np.asarray(v, float), f)
        assert r.errors == [] and r.warnings == []
        assert r.n_vertices == len(v) and r.n_faces == len(f)


def test_every_error_is_found_and_named():
    v, f = grid_disk(3, 1.0)  # 16 vertices, 18 faces
    v = np.asarray(v, float)
    cases = []
    nan = v.copy()
    nan[5, 1] = np.nan
    cases.append((nan, f, "nan_vertices", "NaN or infinite coordinates"))
    cases.append((v, np.r_[f, [[0, 0, 1]]], "repeated_index_faces", "use the same vertex twice"))
    flat = v.copy()
    flat[5] = 0.5 * (flat[0] + flat[4])  # onto the edge 0–4 of its face (0, 4, 5): that face collapses
    cases.append((flat, f, "degenerate_faces", "zero area"))
    cases.append((v, np.r_[f, f[:1, [1, 2, 0]]], "duplicate_faces", "duplicates of other faces"))
    fin = np.r_[v, [[0.5, 0.5, 1.0]]]  # a fin: a third face on an interior edge
    e = f[0, [0, 2]]  # the diagonal 0–5, shared by two faces
    cases.append((fin, np.r_[f, [[e[0], e[1], len(v)]]], "nonmanifold_edges", "non-manifold edges"))
    bow = np.r_[v, [[3.0, 0.0, 0.0], [3.0, 1.0, 0.0]]]  # a second fan at corner vertex 0 (a bow tie)
    cases.append((bow, np.r_[f, [[0, len(v), len(v) + 1]]], "nonmanifold_vertices", "do not form one fan"))
    flipped = f.copy()
    flipped[3] = flipped[3, [0, 2, 1]]
    cases.append((v, flipped, "misoriented_edges", "opposite winding"))
    for vv, ff, field, sentence in cases:
        r = _report(vv, ff)
        assert len(getattr(r, field)) > 0, field
        assert any(sentence in e for e in r.errors), (field, r.errors)
        with pytest.raises(MeshError, match="Cannot use this mesh"):
            validate_triangle_mesh(vv, ff)
    # winding is only checked when asked
    assert _report(v, flipped, require_orientable=False).errors == []


def test_loose_vertices_are_a_warning_and_shapes_are_checked():
    v, f = grid_disk(3, 1.0)
    r = validate_triangle_mesh(np.r_[v, [[9.0, 9.0, 9.0]]], f)
    assert list(r.loose_vertices) == [len(v)] and r.errors == [] and "1 loose vertices" in r.warnings[0]
    # a NaN on a loose vertex is not an error: no face uses it
    assert validate_triangle_mesh(np.r_[v, [[np.nan, 0.0, 0.0]]], f).errors == []
    with pytest.raises(MeshError, match="no faces"):
        validate_triangle_mesh(v, np.zeros((0, 3), int))
    assert _report(v, np.zeros((0, 3), int)).errors == ["the mesh has no faces"]
    with pytest.raises(MeshError, match=r"\(m, 3\)"):
        validate_triangle_mesh(v, np.c_[f, f[:, :1]])
    with pytest.raises(MeshError, match="do not exist"):
        validate_triangle_mesh(v, f + len(v))
    with pytest.raises(MeshError, match="do not exist"):
        validate_triangle_mesh(v, f - 100)


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_the_zero_area_test_is_relative_to_the_mesh_size(scale):
    """A face a millionth of the mean edge thin is not degenerate at any scale; one at round-off level is."""
    v, f = grid_disk(3, 1.0)
    v = np.asarray(v, float) * scale
    thin = v.copy()
    thin[5] = 0.5 * (thin[0] + thin[4]) + [0.0, 1e-6 * scale / 3, 0.0]
    assert len(_report(thin, f).degenerate_faces) == 0
    flat = v.copy()
    flat[5] = 0.5 * (flat[0] + flat[4]) + [0.0, 1e-14 * scale, 0.0]
    assert len(_report(flat, f).degenerate_faces) > 0
