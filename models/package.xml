<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format2.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="2">
  <name>drake_collab_models</name>
  <version>0.1.0</version>
  <description>
    Robot and cell models for drake_collab: KUKA LBR iiwa 14 R820, KUKA LWR 4+
    and a work table, built from primitive geometry (no meshes).
  </description>
  <maintainer email="drake-collab@example.com">drake_collab developers</maintainer>
  <license>BSD-3-Clause</license>
  <export>
  </export>
</package>
