<?xml version="1.0"?>
<!-- The demo cloud (make demo writes out/demo.vdb) with the thesis's three
     exterior lights (Fig. 5.2) and two interior lights read from a points
     file: the thesis's workflow, single scattering with hand-placed interior
     lights standing in for the multiple scattering (its look: the settings'
     multiple_scattering="none" phase="isotropic"; the defaults, full and
     dual, need no interior lights). Render: .venv/bin/cumulo render examples/demo_render.xml -->
<render>
  <volume file="../out/demo.vdb" grid="density"/>
  <settings K="8" step="1" cutoff="0.001" color="1 1 1" dsm_step="1" dsm_cache="../out/dsm_cache" half="true"
            multiple_scattering="none" phase="isotropic"/>
  <camera position="0 3.5 24" aim="0 2.2 0" up="0 1 0" fov="40" width="960" height="540"/>
  <light name="key" type="distant" direction="-0.5 -0.7 -0.4" color="1 0.95 0.82" intensity="0.85" shadow="frustum" resolution="256 256 256"/>
  <light name="fill" type="distant" direction="0.6 -0.2 -0.5" color="0.55 0.65 1" intensity="0.25"/>
  <light name="rim" type="distant" direction="0.2 -0.3 1" color="1 0.82 0.68" intensity="0.45"/>
  <lights_file file="interior_lights.csv" prefix="interior" color="1 0.9 0.8" intensity="0.12" dsm_k="24" box_voxel_size="0.3"/>
  <output exr="../out/demo_render.exr" png="../out/demo_render.png" background="0.22 0.38 0.65" rgb_pack="rim key fill"/>
</render>
