<?xml version="1.0"?>
<area_type_table>
  <version_number>1</version_number>
  <date>2026-01-01</date>
  <entry id="all_area_types"><description>All.</description></entry>
</area_type_table>
