import bpy
obj = bpy.context.object
obj.ddg_shell.material = 'PAPER'
obj.ddg_shell.area_density = 0.08  # kg/m²
obj.ddg_shell.thickness = 0.0001  # m
obj.ddg_shell.youngs_modulus = 4000000000.0  # Pa
obj.ddg_shell.poisson_ratio = 0.3
obj.ddg_shell.air_damping = 0.1
obj.ddg_shell.bending_damping = 0.001
obj.ddg_shell.friction = 0.4
obj.ddg_shell.use_plasticity = True
obj.ddg_shell.substeps = 4
