import bpy
obj = bpy.context.object
obj.ddg_shell.material = 'THIN_METAL'
obj.ddg_shell.area_density = 0.54  # kg/m²
obj.ddg_shell.thickness = 0.0002  # m
obj.ddg_shell.youngs_modulus = 69000000000.0  # Pa
obj.ddg_shell.poisson_ratio = 0.33
obj.ddg_shell.air_damping = 0.05
obj.ddg_shell.bending_damping = 0.0005
obj.ddg_shell.friction = 0.3
obj.ddg_shell.use_plasticity = True
obj.ddg_shell.substeps = 8
