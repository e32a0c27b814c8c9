<model preset="cumulus" voxel_size="0.05" flat_base="true">
  <layer amplitude="0.3" frequency="2" octaves="3.5"/>
  <advection strength="0.5" time="1" shear="0.2" wind="1,0,0"/>
</model>
