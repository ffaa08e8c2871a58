<?xml version="1.0"?>
<package format="2">
  <name>hardprobe</name>
  <version>0.1.0</version>
  <description>Models of the hardprobe cell: UR5e, load cell and stylus, table, camera tripod,
    benchmark objects. Everything resolves offline as package://hardprobe/...</description>
  <maintainer email="dev@hardprobe.invalid">hardprobe developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
