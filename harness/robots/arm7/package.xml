<?xml version="1.0"?>
<package format="3"><name>arm7</name><version>0.1.0</version><description>arm7, written by scripts/robots/make_arm7.py</description><maintainer email="none@example.org">harness</maintainer><license>MIT</license></package>
