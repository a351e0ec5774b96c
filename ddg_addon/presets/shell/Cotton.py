import bpy
obj = bpy.context.object
obj.ddg_shell.material = 'COTTON'
obj.ddg_shell.area_density = 0.15  # kg/m²
obj.ddg_shell.thickness = 7.745966692414834e-05  # m
obj.ddg_shell.youngs_modulus = 117480494.8349583  # Pa
obj.ddg_shell.poisson_ratio = 0.3
obj.ddg_shell.air_damping = 0.1
obj.ddg_shell.bending_damping = 0.0
obj.ddg_shell.friction = 0.3
obj.ddg_shell.use_plasticity = False
obj.ddg_shell.substeps = 2
