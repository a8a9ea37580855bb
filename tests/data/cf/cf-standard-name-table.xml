<?xml version="1.0"?>
<standard_name_table>
  <version_number>1</version_number>
  <last_modified>2026-01-01T00:00:00Z</last_modified>
  <institution>spectralcells tests</institution>
  <contact>none</contact>
  <entry id="time">
    <canonical_units>s</canonical_units>
    <grib></grib>
    <amip></amip>
    <description>Time.</description>
  </entry>
</standard_name_table>
