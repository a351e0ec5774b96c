import bpy
obj = bpy.context.object
obj.ddg_shell.material = 'RUBBER'
obj.ddg_shell.area_density = 1.1  # kg/m²
obj.ddg_shell.thickness = 0.001  # m
obj.ddg_shell.youngs_modulus = 2000000.0  # Pa
obj.ddg_shell.poisson_ratio = 0.49
obj.ddg_shell.air_damping = 0.05
obj.ddg_shell.bending_damping = 0.001
obj.ddg_shell.friction = 0.8
obj.ddg_shell.use_plasticity = False
obj.ddg_shell.substeps = 2
