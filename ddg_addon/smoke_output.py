"""Renderable smoke without the add-on: a point mesh, a Geometry Nodes group and a volume material.

The bake of a DDG Smoke domain writes ``<domain>_ddg_smoke``, a vertex-only
mesh (world coordinates, identity transform) whose points are the solver's
sample points (tet centroids). Every baked frame ``f`` adds two float POINT
attributes, named by absolute frame:

* ``density_0001`` … — smoke density (dimensionless, emitters add ``rate``
  per second);
* ``temperature_0001`` … — temperature in the solver's units (ambient
  ``ambient_temperature``).

A Geometry Nodes modifier (group ``DDG Smoke Volume``, built by
:func:`ensure_volume_group`; only built-in nodes, so the .blend renders with
the add-on disabled or uninstalled) turns the frame into a volume:

  Scene Time › Frame, rounded and clamped to the baked range
  › "density_" + 4-digit frame (Value to String of frame + 10000, Slice String drops the leading 1)
  › Named Attribute › Sample Index at the Sample Nearest point of each voxel centre
  › Volume Cube over the sample points' bounds (grid ``density``), zero farther than
    ``Cutoff`` from every sample (outside the container);
  the same for temperature as ``heat = clamp((T − T_ambient)·Heat Scale, 0, 1)``,
  stored into the same volume as grid ``heat`` (Get/Store Named Grid);
  › Set Material (the modifier's Material input).

The material (``<domain>_ddg_smoke``, :func:`ensure_smoke_material`) is a
Principled Volume: scattering density ``density × Density Scale`` and an
emission ``heat × Emission Strength`` coloured like a flame (dark red → orange
→ pale yellow). Hot smoke therefore glows and renders even in a scene with no
lights and no world.

Surface flows (ch. 9 §5) bake onto a copy of the surface mesh,
``<domain>_ddg_smoke``, with per-frame FLOAT_VECTOR POINT attributes
``dye_0001`` … (linear RGB); group ``DDG Surface Dye`` stores the current
frame's dye as colour attribute ``ddg_dye`` for the material
(:func:`ensure_dye_material`), which shows it as base colour plus a faint
emission (visible without lights).

Everything here is bpy; the numbers come from ``solvers.fluid``.
"""

from __future__ import annotations


import bpy
import numpy as np

__all__ = [
    "OUTPUT_SUFFIX", "SOURCE_PROP", "VOLUME_GROUP", "DYE_GROUP", "frame_attribute", "output_object",
    "ensure_volume_group", "ensure_dye_group", "ensure_smoke_material", "ensure_dye_material",
    "volume_grid_layout", "modifier_inputs", "SmokeVolumeWriter", "SurfaceDyeWriter", "remove_smoke_output", "FRAME_LIMIT",
]

OUTPUT_SUFFIX = "_ddg_smoke"
SOURCE_PROP = "ddg_smoke_source"  # custom property on the output object: the domain it was baked from
HIDDEN_PROP = "ddg_smoke_domain_hidden"  # (hide_render, display_type) of the domain before the bake hid it
VOLUME_GROUP = "DDG Smoke Volume"
DYE_GROUP = "DDG Surface Dye"
GROUP_VERSION = 1
FRAME_LIMIT = 9999  # names carry 4 digits: frames 0 … 9999
FIELDS = ("density", "temperature")


def _replace_point_attribute(attributes, name, data_type, values):
    """(Re)create the POINT attribute ``name`` of the add-on's output mesh and fill it with ``values``
    (FLOAT: ``(n,)``; FLOAT_VECTOR: ``(3n,)``). A re-bake replaces the frame's old attribute."""
    old = attributes.get(name)
    if old is not None:
        attributes.remove(old)
    key = "value" if data_type == "FLOAT" else "vector"
    attributes.new(name=name, type=data_type, domain="POINT").data.foreach_set(key, values)


def frame_attribute(field: str, frame: int) -> str:
    """``'density_0001'``: the attribute holding ``field`` at absolute frame ``frame``."""
    return f"{field}_{int(frame):04d}"


def output_object(domain):
    """The output object baked from ``domain`` (``<name>_ddg_smoke``), or None."""
    cand = bpy.data.objects.get(domain.name + OUTPUT_SUFFIX)
    if cand is not None and cand.type == "MESH" and cand.get(SOURCE_PROP) == domain.name:
        return cand
    return None


# --- node-tree helpers (one code path for Blender 4.2 … 5.x) ------------------------------


def _socket(ng, name, in_out, socket_type, default=None, min_value=None, max_value=None, description=""):
    item = ng.interface.new_socket(name, in_out=in_out, socket_type=socket_type, description=description)
    if default is not None and hasattr(item, "default_value"):
        item.default_value = default
    if min_value is not None and hasattr(item, "min_value"):
        item.min_value = min_value
    if max_value is not None and hasattr(item, "max_value"):
        item.max_value = max_value
    return item


def _math(nodes, links, op, a, b=None, clamp=False, location=(0, 0)):
    node = nodes.new("ShaderNodeMath")
    node.operation = op
    node.use_clamp = clamp
    node.location = location
    for i, v in enumerate((a, b)):
        if v is None:
            continue
        if isinstance(v, bpy.types.NodeSocket):
            links.new(v, node.inputs[i])
        else:
            node.inputs[i].default_value = v
    return node.outputs[0]


def _frame_string(nodes, links, group_in, x=-1400):
    """String socket with the current frame, rounded, clamped to [Frame Start, Frame End], as 4 digits."""
    time = nodes.new("GeometryNodeInputSceneTime")
    time.location = (x, 0)
    frame = _math(nodes, links, "ROUND", time.outputs["Frame"], location=(x + 180, 0))
    frame = _math(nodes, links, "MAXIMUM", frame, group_in.outputs["Frame Start"], location=(x + 360, 0))
    frame = _math(nodes, links, "MINIMUM", frame, group_in.outputs["Frame End"], location=(x + 540, 0))
    frame = _math(nodes, links, "ADD", frame, 10000.0, location=(x + 720, 0))
    to_str = nodes.new("FunctionNodeValueToString")
    to_str.location = (x + 900, 0)
    links.new(frame, to_str.inputs["Value"])
    to_str.inputs["Decimals"].default_value = 0
    digits = nodes.new("FunctionNodeSliceString")  # "10001" → "0001"
    digits.location = (x + 1080, 0)
    links.new(to_str.outputs["String"], digits.inputs["String"])
    digits.inputs["Position"].default_value = 1
    digits.inputs["Length"].default_value = 4
    return digits.outputs["String"]


def _attribute_name(nodes, links, digits, prefix, location):
    rep = nodes.new("FunctionNodeReplaceString")
    rep.location = location
    rep.inputs["String"].default_value = prefix + "#"
    rep.inputs["Find"].default_value = "#"
    links.new(digits, rep.inputs["Replace"])
    return rep.outputs["String"]


def _fresh_group(name):
    old = bpy.data.node_groups.get(name)
    if old is not None and old.bl_idname == "GeometryNodeTree" and old.get("ddg_version") == GROUP_VERSION:
        return old, False
    ng = bpy.data.node_groups.new(name, "GeometryNodeTree")
    if old is not None:  # an outdated copy: move its users over, then drop it
        old.user_remap(ng)
        bpy.data.node_groups.remove(old)
        ng.name = name
    ng["ddg_version"] = GROUP_VERSION
    return ng, True


def ensure_volume_group():
    """The Geometry Nodes group ``DDG Smoke Volume`` (built once per file; see the module docstring)."""
    ng, new = _fresh_group(VOLUME_GROUP)
    if not new:
        return ng
    ng.description = "DDG Smoke: the baked frame's density_#### / temperature_#### point attributes as a volume"
    _socket(ng, "Geometry", "INPUT", "NodeSocketGeometry")
    _socket(ng, "Frame Start", "INPUT", "NodeSocketInt", 1, description="First baked frame (held before it)")
    _socket(ng, "Frame End", "INPUT", "NodeSocketInt", 1, description="Last baked frame (held after it)")
    _socket(ng, "Min", "INPUT", "NodeSocketVector", (-1.0, -1.0, -1.0), description="Volume box corner, m")
    _socket(ng, "Max", "INPUT", "NodeSocketVector", (1.0, 1.0, 1.0), description="Volume box corner, m")
    for axis in "XYZ":
        _socket(ng, f"Resolution {axis}", "INPUT", "NodeSocketInt", 32, 2, 1024, description="Voxels along the box")
    _socket(ng, "Cutoff", "INPUT", "NodeSocketFloat", 0.1, 0.0,
            description="Voxels farther than this from every sample point are empty (outside the container), m")
    _socket(ng, "Ambient Temperature", "INPUT", "NodeSocketFloat", 0.0, description="Temperature that does not glow")
    _socket(ng, "Heat Scale", "INPUT", "NodeSocketFloat", 1.0,
            description="heat = (T − ambient) × this, clamped to [0, 1]; 1 / (emitter − ambient temperature)")
    _socket(ng, "Material", "INPUT", "NodeSocketMaterial")
    _socket(ng, "Geometry", "OUTPUT", "NodeSocketGeometry")
    nodes, links = ng.nodes, ng.links
    gin = nodes.new("NodeGroupInput")
    gin.location = (-1700, 0)
    gout = nodes.new("NodeGroupOutput")
    gout.location = (900, 0)
    points = gin.outputs["Geometry"]
    digits = _frame_string(nodes, links, gin)
    nearest = nodes.new("GeometryNodeSampleNearest")  # Sample Position: the voxel centre (implicit Position)
    nearest.location = (-300, -400)
    nearest.domain = "POINT"
    links.new(points, nearest.inputs["Geometry"])

    def sample(value, data_type, y):
        node = nodes.new("GeometryNodeSampleIndex")
        node.location = (-100, y)
        node.data_type = data_type
        node.domain = "POINT"
        links.new(points, node.inputs["Geometry"])
        links.new(value, node.inputs["Value"])
        links.new(nearest.outputs["Index"], node.inputs["Index"])
        return node.outputs["Value"]

    position = nodes.new("GeometryNodeInputPosition")
    position.location = (-300, -600)
    near_pos = sample(position.outputs["Position"], "FLOAT_VECTOR", -600)
    dist = nodes.new("ShaderNodeVectorMath")
    dist.operation = "DISTANCE"
    dist.location = (100, -600)
    links.new(near_pos, dist.inputs[0])
    links.new(position.outputs["Position"], dist.inputs[1])
    inside = _math(nodes, links, "LESS_THAN", dist.outputs["Value"], gin.outputs["Cutoff"], location=(300, -600))

    def cube(field, y):
        name = _attribute_name(nodes, links, digits, field + "_", (-500, y))
        attr = nodes.new("GeometryNodeInputNamedAttribute")
        attr.location = (-300, y)
        attr.data_type = "FLOAT"
        links.new(name, attr.inputs["Name"])
        value = sample(attr.outputs["Attribute"], "FLOAT", y)
        if field == "temperature":
            value = _math(nodes, links, "SUBTRACT", value, gin.outputs["Ambient Temperature"], location=(100, y))
            value = _math(nodes, links, "MULTIPLY", value, gin.outputs["Heat Scale"], clamp=True, location=(200, y))
        value = _math(nodes, links, "MULTIPLY", value, inside, location=(400, y))
        vc = nodes.new("GeometryNodeVolumeCube")
        vc.location = (550, y)
        links.new(value, vc.inputs["Density"])
        vc.inputs["Background"].default_value = 0.0
        links.new(gin.outputs["Min"], vc.inputs["Min"])
        links.new(gin.outputs["Max"], vc.inputs["Max"])
        for axis in "XYZ":
            links.new(gin.outputs[f"Resolution {axis}"], vc.inputs[f"Resolution {axis}"])
        return vc.outputs["Volume"]

    density = cube("density", 200)
    heat = cube("temperature", -200)
    grid = nodes.new("GeometryNodeGetNamedGrid")  # the Volume Cube's grid is called "density": rename to "heat"
    grid.location = (700, -200)
    links.new(heat, grid.inputs["Volume"])
    grid.inputs["Name"].default_value = "density"
    store = nodes.new("GeometryNodeStoreNamedGrid")
    store.location = (700, 200)
    links.new(density, store.inputs["Volume"])
    store.inputs["Name"].default_value = "heat"
    links.new(grid.outputs["Grid"], store.inputs["Grid"])
    setmat = nodes.new("GeometryNodeSetMaterial")
    setmat.location = (800, 200)
    links.new(store.outputs["Volume"], setmat.inputs["Geometry"])
    links.new(gin.outputs["Material"], setmat.inputs["Material"])
    links.new(setmat.outputs["Geometry"], gout.inputs["Geometry"])
    return ng


def ensure_dye_group():
    """Geometry Nodes group ``DDG Surface Dye``: the frame's ``dye_####`` → colour attribute ``ddg_dye``."""
    ng, new = _fresh_group(DYE_GROUP)
    if not new:
        return ng
    ng.description = "DDG surface flow: the baked frame's dye_#### point attribute as the colour attribute ddg_dye"
    _socket(ng, "Geometry", "INPUT", "NodeSocketGeometry")
    _socket(ng, "Frame Start", "INPUT", "NodeSocketInt", 1)
    _socket(ng, "Frame End", "INPUT", "NodeSocketInt", 1)
    _socket(ng, "Geometry", "OUTPUT", "NodeSocketGeometry")
    nodes, links = ng.nodes, ng.links
    gin = nodes.new("NodeGroupInput")
    gin.location = (-1700, 200)
    gout = nodes.new("NodeGroupOutput")
    gout.location = (400, 200)
    digits = _frame_string(nodes, links, gin)
    name = _attribute_name(nodes, links, digits, "dye_", (-300, -100))
    attr = nodes.new("GeometryNodeInputNamedAttribute")
    attr.location = (-100, -100)
    attr.data_type = "FLOAT_VECTOR"
    links.new(name, attr.inputs["Name"])
    store = nodes.new("GeometryNodeStoreNamedAttribute")
    store.location = (150, 200)
    store.data_type = "FLOAT_COLOR"
    store.domain = "POINT"
    links.new(gin.outputs["Geometry"], store.inputs["Geometry"])
    store.inputs["Name"].default_value = "ddg_dye"
    links.new(attr.outputs["Attribute"], store.inputs["Value"])
    links.new(store.outputs["Geometry"], gout.inputs["Geometry"])
    return ng


MATERIAL_PROP = "ddg_smoke_material"  # marker: a material the bake built
SETTINGS_PROP = "ddg_smoke_settings"  # the panel values the last bake wrote into it


def _new_material(name):
    mat = bpy.data.materials.get(name)
    if mat is None or not mat.get(MATERIAL_PROP):  # never rebuild a user's material that has our name
        mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True  # always on (and deprecated) from 5.0
    mat.node_tree.nodes.clear()
    return mat


def _reusable(mat):
    """The material of an earlier bake to reuse: any material the user put there, ours while it has its nodes
    (``None``: build one)."""
    if mat is None:
        return None
    if mat.get(MATERIAL_PROP) and (getattr(mat, "node_tree", None) is None or not len(mat.node_tree.nodes)):
        return None
    return mat


def _update_changed_settings(mat, settings, apply):
    """Re-bake: write only the panel values that changed since the last bake (``apply(key, value)``), so that
    edits made to the material itself survive; remember what was written."""
    old = mat.get(SETTINGS_PROP)
    old = dict(old.to_dict() if hasattr(old, "to_dict") else (old or {}))
    for key, value in settings.items():
        prev = old.get(key)
        same = prev is not None and np.allclose(np.asarray(prev, float), np.asarray(value, float))
        if not same:
            apply(key, value)
    mat[SETTINGS_PROP] = {k: (list(v) if isinstance(v, (tuple, list, np.ndarray)) else float(v)) for k, v in settings.items()}


def ensure_smoke_material(name, *, color=(0.8, 0.8, 0.8), density_scale=5.0, emission_strength=4.0,
                          anisotropy=0.3, existing=None):
    """Principled Volume material reading grids ``density`` and ``heat``.

    ``density_scale``: extinction per unit density (1/m); ``emission_strength``:
    emission of fully hot smoke (W/m³-like, Cycles units); colour ramp over heat
    0 → 1 from dark red to pale yellow. ``existing``: the material of an earlier
    bake — it is reused, not rebuilt: a user's edits to it survive a re-bake; of
    the settings above only those changed since the last bake are written into it
    (into the nodes that still exist). A material the add-on did not build is used
    as it is.
    """
    settings = {"color": tuple(color), "density_scale": density_scale, "emission_strength": emission_strength,
                "anisotropy": anisotropy}
    mat = _reusable(existing)
    if mat is not None:
        if mat.get(MATERIAL_PROP):
            nodes = mat.node_tree.nodes

            def apply(key, value):
                vol = next((n for n in nodes if n.bl_idname == "ShaderNodeVolumePrincipled"), None)
                label = {"density_scale": "Density Scale", "emission_strength": "Emission Strength"}.get(key)
                if label is not None:
                    node = next((n for n in nodes if n.label == label and n.bl_idname == "ShaderNodeMath"), None)
                    if node is not None:
                        node.inputs[1].default_value = value
                elif vol is not None and key == "color":
                    vol.inputs["Color"].default_value = (*value, 1.0)
                elif vol is not None and key == "anisotropy":
                    vol.inputs["Anisotropy"].default_value = value

            _update_changed_settings(mat, settings, apply)
        return mat
    mat = _new_material(name)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (600, 0)
    vol = nodes.new("ShaderNodeVolumePrincipled")
    vol.location = (300, 0)
    vol.inputs["Color"].default_value = (*color, 1.0)
    vol.inputs["Anisotropy"].default_value = anisotropy
    dens = nodes.new("ShaderNodeAttribute")
    dens.location = (-300, 150)
    dens.attribute_name = "density"
    heat = nodes.new("ShaderNodeAttribute")
    heat.location = (-300, -200)
    heat.attribute_name = "heat"
    scale = nodes.new("ShaderNodeMath")
    scale.operation = "MULTIPLY"
    scale.location = (0, 150)
    scale.label = "Density Scale"
    links.new(dens.outputs["Fac"], scale.inputs[0])
    scale.inputs[1].default_value = density_scale
    links.new(scale.outputs[0], vol.inputs["Density"])
    ramp = nodes.new("ShaderNodeValToRGB")
    ramp.location = (0, -150)
    els = ramp.color_ramp.elements
    els[0].position, els[0].color = 0.0, (0.25, 0.02, 0.0, 1.0)
    els[1].position, els[1].color = 1.0, (1.0, 0.85, 0.45, 1.0)
    mid = els.new(0.45)
    mid.color = (1.0, 0.3, 0.03, 1.0)
    links.new(heat.outputs["Fac"], ramp.inputs["Fac"])
    links.new(ramp.outputs["Color"], vol.inputs["Emission Color"])
    glow = nodes.new("ShaderNodeMath")
    glow.operation = "MULTIPLY"
    glow.location = (0, -400)
    glow.label = "Emission Strength"
    links.new(heat.outputs["Fac"], glow.inputs[0])
    glow.inputs[1].default_value = emission_strength
    links.new(glow.outputs[0], vol.inputs["Emission Strength"])
    links.new(vol.outputs["Volume"], out.inputs["Volume"])
    mat[MATERIAL_PROP] = True
    mat[SETTINGS_PROP] = {k: (list(v) if isinstance(v, tuple) else float(v)) for k, v in settings.items()}
    return mat


def ensure_dye_material(name, *, emission=0.15, roughness=0.6, existing=None):
    """Principled BSDF whose base colour (and a faint emission) is the colour attribute ``ddg_dye``.

    ``existing``: the material of an earlier bake, reused as it is (a user's edits survive a re-bake)."""
    mat = _reusable(existing)
    if mat is not None:
        return mat
    mat = _new_material(name)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (500, 0)
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (150, 0)
    bsdf.inputs["Roughness"].default_value = roughness
    attr = nodes.new("ShaderNodeAttribute")
    attr.location = (-200, 0)
    attr.attribute_name = "ddg_dye"
    links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    emit_color = bsdf.inputs.get("Emission Color") or bsdf.inputs.get("Emission")
    links.new(attr.outputs["Color"], emit_color)
    if "Emission Strength" in bsdf.inputs:
        bsdf.inputs["Emission Strength"].default_value = emission
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    mat[MATERIAL_PROP] = True
    return mat


# --- the grid the volume is sampled on -----------------------------------------------------


def volume_grid_layout(points, *, voxel_factor=0.75, max_resolution=256, max_voxels=8_000_000):
    """Box, resolution and cutoff for the Volume Cube over sample points ``(k, 3)`` (world, m).

    The sample spacing ``h`` is the median nearest-neighbour distance; voxels
    are ``voxel_factor · h`` (at most ``max_resolution`` per axis and
    ``max_voxels`` in all), the box is the points' bounds grown by ``h`` and
    the cutoff is ``1.25 h``. Returns a dict (``min``, ``max``, ``resolution``
    (3,) int, ``cutoff``, ``spacing``).
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points, float)
    if len(p) < 2:
        raise ValueError("need at least two sample points")
    d, _ = cKDTree(p).query(p, k=2)
    h = float(np.median(d[:, 1]))
    if not h > 0:
        raise ValueError("sample points coincide")
    lo, hi = p.min(0) - h, p.max(0) + h
    extent = hi - lo
    res = np.ceil(extent / (voxel_factor * h)).astype(int)
    shrink = max(1.0, res.max() / max_resolution, (np.prod(res.astype(float)) / max_voxels) ** (1 / 3))
    res = np.maximum(np.ceil(res / shrink).astype(int), 2)
    return {"min": lo, "max": hi, "resolution": res, "cutoff": 1.25 * h, "spacing": h}


# --- writers ---------------------------------------------------------------------------------


def _input_items(mod):
    return [i for i in mod.node_group.interface.items_tree
            if getattr(i, "in_out", None) == "INPUT" and getattr(i, "socket_type", "") != "NodeSocketGeometry"]


def _set_inputs(mod, values):
    """Set a Geometry Nodes modifier's inputs by interface name.

    Blender 5.x keeps them in ``mod.properties.inputs.<identifier>.value``;
    4.x in ID properties, ``mod[identifier]``.
    """
    inputs = getattr(getattr(mod, "properties", None), "inputs", None)
    for item in _input_items(mod):
        if item.name not in values:
            continue
        v = values[item.name]
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if inputs is not None:
            getattr(inputs, item.identifier).value = v
        else:
            mod[item.identifier] = v


def modifier_inputs(mod) -> dict:
    """``{interface name: value}`` of a Geometry Nodes modifier's non-geometry inputs (4.x and 5.x)."""
    inputs = getattr(getattr(mod, "properties", None), "inputs", None)
    out = {}
    for item in _input_items(mod):
        if inputs is not None:
            v = getattr(inputs, item.identifier).value
        elif item.identifier in mod.keys():
            v = mod[item.identifier]
        else:
            continue
        if hasattr(v, "__len__") and not isinstance(v, str) and not isinstance(v, bpy.types.ID):
            v = tuple(v)
        out[item.name] = v
    return out


def _link_like(obj, domain):
    collection = domain.users_collection[0] if domain.users_collection else bpy.context.scene.collection
    collection.objects.link(obj)


def _save_domain_look(out, domain):
    """Remember the domain's visibility once (``"hide_render|hide_viewport|display_type"``) for the clear."""
    if HIDDEN_PROP not in out:
        out[HIDDEN_PROP] = f"{int(domain.hide_render)}|{int(domain.hide_viewport)}|{domain.display_type}"


def _restore_domain_look(out, domain):
    saved = out.get(HIDDEN_PROP)
    if not saved or domain is None:
        return
    hide_render, hide_viewport, display = str(saved).split("|")
    domain.hide_render = hide_render == "1"
    domain.hide_viewport = hide_viewport == "1"
    domain.display_type = display


def _remove_frame_attributes(mesh, prefixes):
    names = [a.name for a in mesh.attributes if any(a.name.startswith(p) and a.name[len(p):].isdigit() for p in prefixes)]
    for n in names:
        mesh.attributes.remove(mesh.attributes[n])
    return len(names)


class SmokeVolumeWriter:
    """Bake writer: frame data ``{'density': (k,), 'temperature': (k,)}`` → attributes on ``<domain>_ddg_smoke``.

    Nothing changes until the first frame is written: then the output object
    is created (or its mesh rebuilt with the new ``points``, the previous
    bake's attributes dropped), so a bake cancelled or refused before its
    first frame leaves an earlier bake intact. ``finish()`` sets the Geometry
    Nodes inputs (baked frame range, box, resolution, cutoff, heat scale) and
    the material.

    Parameters
    ----------
    domain : the domain object (named in the output's name and ``ddg_smoke_source``).
    points : ``(k, 3)`` world-space sample points, m.
    ambient_temperature, heat_scale : heat = clamp((T − ambient)·heat_scale, 0, 1) drives emission.
    material : dict of :func:`ensure_smoke_material` keywords.
    hide_domain : hide the container in renders (and show it as wire) while the bake exists.
    """

    def __init__(self, domain, points, *, ambient_temperature=0.0, heat_scale=1.0, material=None,
                 hide_domain=True, voxel_factor=0.75):
        self.domain = domain
        self.domain_name = domain.name
        self.points = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
        self.layout = volume_grid_layout(self.points, voxel_factor=voxel_factor)
        self.ambient_temperature = float(ambient_temperature)
        self.heat_scale = float(heat_scale)
        self.material = dict(material or {})
        self.hide_domain = hide_domain
        self.frames: list[int] = []
        self.obj = None

    def _prepare(self):
        name = self.domain_name + OUTPUT_SUFFIX
        out = output_object(self.domain)
        if out is None:
            stale = bpy.data.objects.get(name)
            if stale is not None:  # a user object with our name but not our marker: never touch it
                raise PermissionError(f"an object named {name!r} exists and was not made by DDG Smoke; rename it")
            mesh = bpy.data.meshes.new(name)
            out = bpy.data.objects.new(name, mesh)
            _link_like(out, self.domain)
            out[SOURCE_PROP] = self.domain_name
        mesh = out.data
        mesh.clear_geometry()
        mesh.vertices.add(len(self.points))
        mesh.vertices.foreach_set("co", self.points.ravel())
        mesh.update()
        out.matrix_world = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
        if self.hide_domain:  # the container would hide the smoke: wire in the viewport, not rendered
            _save_domain_look(out, self.domain)
            self.domain.hide_render = True
            self.domain.display_type = "WIRE"
        elif HIDDEN_PROP in out:  # an earlier bake hid it and the option is off now: show it as it was
            _restore_domain_look(out, self.domain)
            del out[HIDDEN_PROP]
        self.obj = out

    def write(self, frame: int, data) -> None:
        if self.obj is None:
            self._prepare()
        attrs = self.obj.data.attributes
        for field in FIELDS:
            values = np.ascontiguousarray(data[field], np.float32).ravel()
            if len(values) != len(self.points):
                raise ValueError(f"frame {frame}: {len(values)} {field} values for {len(self.points)} sample points")
            _replace_point_attribute(attrs, frame_attribute(field, frame), "FLOAT", values)
        self.frames.append(int(frame))

    def finish(self) -> list[int]:
        frames = sorted(self.frames)
        if not frames:
            return []
        out = self.obj
        out.data.update()
        mod = out.modifiers.get("DDG Smoke")
        if mod is None or mod.type != "NODES":
            mod = out.modifiers.new("DDG Smoke", "NODES")
        previous = modifier_inputs(mod).get("Material") if mod.node_group is not None else None
        if not isinstance(previous, bpy.types.Material):
            previous = out.data.materials[0] if len(out.data.materials) else None
        mat = ensure_smoke_material(self.domain_name + OUTPUT_SUFFIX, existing=previous, **self.material)
        mod.node_group = ensure_volume_group()
        lay = self.layout
        _set_inputs(mod, {"Frame Start": frames[0], "Frame End": frames[-1], "Min": lay["min"], "Max": lay["max"],
                          "Resolution X": int(lay["resolution"][0]), "Resolution Y": int(lay["resolution"][1]),
                          "Resolution Z": int(lay["resolution"][2]), "Cutoff": lay["cutoff"],
                          "Ambient Temperature": self.ambient_temperature, "Heat Scale": self.heat_scale,
                          "Material": mat})
        if not out.data.materials:
            out.data.materials.append(mat)  # the viewport's slot; rendering uses the Set Material node
        out.data.materials[0] = mat
        out["ddg_smoke_frames"] = [frames[0], frames[-1]]
        out.update_tag()
        return frames


class SurfaceDyeWriter:
    """Bake writer for surface flows: frame data ``(n, 3)`` linear RGB dye → ``dye_####`` on a copy of the surface.

    The copy ``<domain>_ddg_smoke`` has the domain's vertices (world space)
    and polygons and a ``DDG Surface Dye`` modifier; the domain itself is
    hidden (viewport and render) while the copy exists and shown again by
    ``object.ddg_smoke_clear``. Like :class:`SmokeVolumeWriter`, nothing
    changes before the first frame.
    """

    def __init__(self, domain, vertices, polygons):
        self.domain = domain
        self.domain_name = domain.name
        self.vertices = np.ascontiguousarray(vertices, np.float32).reshape(-1, 3)
        self.polygons = polygons  # (sizes (p,), flat vertex indices)
        self.frames: list[int] = []
        self.obj = None

    def _prepare(self):
        name = self.domain_name + OUTPUT_SUFFIX
        out = output_object(self.domain)
        if out is None:
            if bpy.data.objects.get(name) is not None:
                raise PermissionError(f"an object named {name!r} exists and was not made by DDG Smoke; rename it")
            out = bpy.data.objects.new(name, bpy.data.meshes.new(name))
            _link_like(out, self.domain)
            out[SOURCE_PROP] = self.domain_name
        mesh = out.data
        mesh.clear_geometry()
        sizes, flat = self.polygons
        mesh.vertices.add(len(self.vertices))
        mesh.vertices.foreach_set("co", self.vertices.ravel())
        mesh.loops.add(len(flat))
        mesh.loops.foreach_set("vertex_index", np.asarray(flat, np.int32))
        mesh.polygons.add(len(sizes))
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32)
        mesh.polygons.foreach_set("loop_start", starts)
        if bpy.app.version < (4, 0, 0):  # loop_total is derived from loop_start since 4.0
            mesh.polygons.foreach_set("loop_total", np.asarray(sizes, np.int32))
        mesh.update(calc_edges=True)
        mesh.validate(verbose=False)
        if hasattr(mesh, "shade_smooth"):
            mesh.shade_smooth()
        out.matrix_world = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
        _save_domain_look(out, self.domain)
        self.domain.hide_render = True
        self.domain.hide_viewport = True
        self.obj = out

    def write(self, frame: int, dye) -> None:
        if self.obj is None:
            self._prepare()
        values = np.ascontiguousarray(dye, np.float32).reshape(-1, 3)
        if len(values) != len(self.vertices):
            raise ValueError(f"frame {frame}: dye for {len(values)} vertices, the surface has {len(self.vertices)}")
        attrs = self.obj.data.attributes
        _replace_point_attribute(attrs, frame_attribute("dye", frame), "FLOAT_VECTOR", values.ravel())
        self.frames.append(int(frame))

    def finish(self) -> list[int]:
        frames = sorted(self.frames)
        if not frames:
            return []
        out = self.obj
        out.data.update()
        previous = out.data.materials[0] if len(out.data.materials) else None
        mat = ensure_dye_material(self.domain_name + OUTPUT_SUFFIX, existing=previous)
        mod = out.modifiers.get("DDG Surface Dye")
        if mod is None or mod.type != "NODES":
            mod = out.modifiers.new("DDG Surface Dye", "NODES")
        mod.node_group = ensure_dye_group()
        _set_inputs(mod, {"Frame Start": frames[0], "Frame End": frames[-1]})
        if previous is not mat:
            out.data.materials.clear()
            out.data.materials.append(mat)
        out["ddg_smoke_frames"] = [frames[0], frames[-1]]
        out.update_tag()
        return frames


def remove_smoke_output(domain) -> int:
    """Delete ``<domain>_ddg_smoke`` (object, mesh, its material) and show the domain as before; returns items removed."""
    out = output_object(domain)
    if out is None:
        return 0
    _restore_domain_look(out, domain)
    mesh = out.data
    mats = [m for m in mesh.materials if m is not None and m.get(MATERIAL_PROP)]
    groups = [m.node_group for m in out.modifiers if m.type == "NODES" and m.node_group is not None]
    bpy.data.objects.remove(out)
    removed = 1
    if mesh.users == 0:
        bpy.data.meshes.remove(mesh)
    for m in mats:
        if m.users == 0:
            bpy.data.materials.remove(m)
            removed += 1
    for g in groups:
        if g.users == 0 and g.name in (VOLUME_GROUP, DYE_GROUP):
            bpy.data.node_groups.remove(g)
    return removed
