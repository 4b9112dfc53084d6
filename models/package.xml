<?xml version="1.0"?>
<package format="2">
  <!-- Lets Drake's Parser resolve package://drake_exo/... to this folder. -->
  <name>drake_exo</name>
  <version>0.1.0</version>
  <description>Models and scenarios of the drake_exo upper-limb exoskeleton.</description>
  <maintainer email="drake-exo@example.org">drake_exo developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
