<?xml version="1.0"?>
<!-- The thesis's Table 4.1 layers with the advection; see docs/modelling.md. -->
<model preset="thesis" voxels_across="200" density_falloff="0.25">
  <layer octaves="2" fjump="1" roughness="0.3" frequency="2.5" gamma="0.2" amplitude="1.8" billow="0.1" scale="5" seed="1"/>
  <layer octaves="2" fjump="3.2" roughness="0.24" frequency="3.5" gamma="0.4" amplitude="0.6" billow="0.8" scale="4" seed="2"/>
  <layer octaves="3.5" fjump="3.5" roughness="0.5" frequency="5" gamma="1" amplitude="0.2" billow="0.6" scale="1" seed="3"/>
  <advection strength="0.25" time="1">
    <field_a octaves="2" fjump="2.2" roughness="0.5" frequency="1.2" seed="11"/>
    <field_b octaves="2" fjump="2.2" roughness="0.5" frequency="1.5" seed="12"/>
    <mask from="0.5 1 0.5" to="0.5 0 0.5" space="bounds"/>
  </advection>
</model>
