import bpy
obj = bpy.context.object
obj.ddg_shell.material = 'SILK'
obj.ddg_shell.area_density = 0.04  # kg/m²
obj.ddg_shell.thickness = 6.324555320336759e-05  # m
obj.ddg_shell.youngs_modulus = 43165090.06129838  # Pa
obj.ddg_shell.poisson_ratio = 0.3
obj.ddg_shell.air_damping = 0.2
obj.ddg_shell.bending_damping = 0.0
obj.ddg_shell.friction = 0.2
obj.ddg_shell.use_plasticity = False
obj.ddg_shell.substeps = 2
