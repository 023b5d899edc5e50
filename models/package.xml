<?xml version="1.0"?>
<!-- Lets Drake's PackageMap resolve package://relaff_models/... to this folder (models/paths via
     models.robot.PACKAGE_NAME). Nothing here comes from package://drake_models. -->
<package format="2">
  <name>relaff_models</name>
  <version>0.1.0</version>
  <description>SDFormat models of relaff_drake: the iCub-like robot, the table, the five objects.</description>
  <maintainer email="relaff@example.invalid">relaff_drake</maintainer>
  <license>MIT</license>
</package>
