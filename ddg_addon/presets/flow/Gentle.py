import bpy
obj = bpy.context.object
obj.ddg_flow.step = 0.1
obj.ddg_flow.substeps = 1
obj.ddg_flow.preserve_volume = True
