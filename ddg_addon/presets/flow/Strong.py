import bpy
obj = bpy.context.object
obj.ddg_flow.step = 5.0
obj.ddg_flow.substeps = 2
obj.ddg_flow.preserve_volume = True
